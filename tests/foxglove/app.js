// Mounts Foxglove Studio's App (the role of its studio-web package, without a bundler): app
// settings in memory, one layout (fetched from /layout.json) as the only stored layout, the
// remote-file data source for `?ds=remote-file&ds.url=...` and the websocket source for
// `?ds=foxglove-websocket&ds.url=ws://...`.
(async () => {
  const fox = window; // the UMD bundle assigns its exports onto the global object
  const settings = new Map();
  const listeners = new Map();
  const appConfiguration = {
    get: (key) => settings.get(key),
    set: async (key, value) => {
      settings.set(key, value);
      for (const cb of listeners.get(key) ?? []) cb(value);
    },
    addChangeListener: (key, cb) => listeners.set(key, [...(listeners.get(key) ?? []), cb]),
    removeChangeListener: (key, cb) =>
      listeners.set(key, (listeners.get(key) ?? []).filter((x) => x !== cb)),
  };
  const layoutData = await (await fetch("/layout.json")).json();
  const now = new Date().toISOString();
  const layouts = new Map();
  layouts.set("gsg-patrol", {
    id: "gsg-patrol",
    name: "gsg patrol",
    permission: "CREATOR_WRITE",
    baseline: { data: layoutData, savedAt: now },
    working: undefined,
    syncInfo: undefined,
  });
  const layoutStorage = {
    list: async () => [...layouts.values()],
    get: async (_ns, id) => layouts.get(id),
    put: async (_ns, layout) => (layouts.set(layout.id, layout), layout),
    delete: async (_ns, id) => void layouts.delete(id),
    importLayouts: async () => {},
  };
  fox.overwriteFetch();
  await fox.waitForFonts();
  await fox.initI18n();
  const app = React.createElement(fox.App, {
    deepLinks: [window.location.href],
    dataSources: [new fox.RemoteDataSourceFactory(), new fox.FoxgloveWebSocketDataSourceFactory()],
    appConfiguration,
    layoutStorage,
    extensionLoaders: [],
    enableGlobalCss: true,
  });
  ReactDOM.render(app, document.getElementById("root"));
  console.debug("gsg: app mounted");
})().catch((e) => console.error("gsg: mount failed", e));
