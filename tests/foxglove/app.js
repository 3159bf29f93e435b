// Mounts Foxglove Studio's App (the role of its studio-web package, without a bundler): app
// settings in memory, one layout (fetched from /layout.json) as the only stored layout, the
// remote-file data source for `?ds=remote-file&ds.url=...` and the websocket source for
// `?ds=foxglove-websocket&ds.url=ws://...`.
// The Foxglove SDK's websocket server (gsg node foxglove, foxglove_bridge >= 3) names its protocol
// `foxglove.sdk.v1`: the same protocol as Studio 1.48's `foxglove.websocket.v1` under a new name
// (Foxglove's stance, foxglove/discussions #1131; Lichtblick added the name the same way, its
// PR #819). Studio 1.48 offers only the old name and checks it after the handshake, so this page
// offers the new name too and reports the old one back to Studio — in the page and in the web
// worker where Studio 1.48 opens its websocket. Nothing else is changed.
function sdkProtocolName() {
  const OLD_NAME = "foxglove.websocket.v1";
  const NEW_NAME = "foxglove.sdk.v1";
  self.WebSocket = class extends self.WebSocket {
    constructor(url, protocols) {
      const offered = protocols === undefined ? [] : [].concat(protocols);
      super(url, offered.includes(OLD_NAME) ? [NEW_NAME, ...offered] : protocols);
    }
    get protocol() {
      return super.protocol === NEW_NAME ? OLD_NAME : super.protocol;
    }
  };
}
sdkProtocolName();
// Only a worker whose script opens a websocket gets the shim (read once, synchronously, from this
// page's own server); every other worker runs untouched from its own URL, so its chunk and
// wasm loads keep their paths.
window.Worker = class extends window.Worker {
  constructor(url, options) {
    const href = new URL(url, location.href).href;
    let opensWebSocket = false;
    if (options?.type !== "module" && href.startsWith(location.origin)) {
      const xhr = new XMLHttpRequest();
      xhr.open("GET", href, false);
      xhr.send();
      opensWebSocket = xhr.status === 200 && xhr.responseText.includes("new WebSocket(");
    }
    if (!opensWebSocket) {
      super(url, options);
      return;
    }
    const src = `(${sdkProtocolName})();\nimportScripts(${JSON.stringify(href)});`;
    super(URL.createObjectURL(new Blob([src], { type: "text/javascript" })), options);
  }
};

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
