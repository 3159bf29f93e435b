// A static HTTP server for the Foxglove web harness, answering Range requests (Foxglove's
// remote-file source reads an MCAP file by byte ranges). Routes:
//   /, /app.js           this folder's index.html and app.js
//   /layout.json         the layout file (argument 3)
//   /bag.mcap            the MCAP file (argument 4)
//   /node_modules/...    the installed packages (argument 2)
// Usage: node serve.mjs PORT NODE_MODULES LAYOUT MCAP   (binds 127.0.0.1 only)
import { createServer } from "node:http";
import { createReadStream, statSync } from "node:fs";
import { extname, join, normalize, dirname } from "node:path";
import { fileURLToPath, pathToFileURL } from "node:url";

const [port, modules, layout, bag] = process.argv.slice(2);
const main = import.meta.url === pathToFileURL(process.argv[1] ?? "").href;
if (main && (!port || !modules || !layout || !bag)) {
  console.error("usage: node serve.mjs PORT NODE_MODULES LAYOUT MCAP");
  process.exit(2);
}
const here = dirname(fileURLToPath(import.meta.url));
const types = {
  ".html": "text/html", ".js": "text/javascript", ".json": "application/json",
  ".wasm": "application/wasm", ".png": "image/png", ".svg": "image/svg+xml",
  ".woff2": "font/woff2", ".woff": "font/woff", ".ttf": "font/ttf", ".mcap": "application/octet-stream",
};

/** The file a URL path names, or undefined (nothing outside the four roots is served). */
export function resolve(path, roots = { modules, layout, bag }) {
  if (path === "/" || path === "/index.html") return join(here, "index.html");
  if (path === "/app.js") return join(here, "app.js");
  if (path === "/layout.json") return roots.layout;
  if (path === "/bag.mcap") return roots.bag;
  if (path.startsWith("/node_modules/")) {
    const rel = normalize(path.slice("/node_modules/".length));
    if (rel.startsWith("..") || rel.startsWith("/")) return undefined;
    return join(roots.modules, rel);
  }
  return undefined;
}

/** [start, end] (inclusive) of a `bytes=a-b` header for a file of `size` bytes, or null. */
export function range(header, size) {
  const m = /^bytes=(\d*)-(\d*)$/.exec(header ?? "");
  if (!m || (m[1] === "" && m[2] === "")) return null;
  let start, end;
  if (m[1] === "") {
    start = Math.max(0, size - Number(m[2]));
    end = size - 1;
  } else {
    start = Number(m[1]);
    end = m[2] === "" ? size - 1 : Math.min(Number(m[2]), size - 1);
  }
  return start <= end && start < size ? [start, end] : null;
}

if (main) serve();

function serve() {
createServer((req, res) => {
  const path = decodeURIComponent(new URL(req.url, "http://x").pathname);
  const file = resolve(path);
  let size;
  try {
    size = file && statSync(file).isFile() ? statSync(file).size : undefined;
  } catch {
    size = undefined;
  }
  if (size === undefined) {
    res.writeHead(404).end("not found");
    return;
  }
  const headers = {
    "content-type": types[extname(file)] ?? "application/octet-stream",
    "accept-ranges": "bytes",
    "access-control-allow-origin": "*",
    "cache-control": "no-store",
  };
  if (req.headers.range) {
    const r = range(req.headers.range, size);
    if (!r) {
      res.writeHead(416, { "content-range": `bytes */${size}` }).end();
      return;
    }
    res.writeHead(206, { ...headers, "content-range": `bytes ${r[0]}-${r[1]}/${size}`, "content-length": r[1] - r[0] + 1 });
    if (req.method === "HEAD") return res.end();
    createReadStream(file, { start: r[0], end: r[1] }).pipe(res);
    return;
  }
  res.writeHead(200, { ...headers, "content-length": size });
  if (req.method === "HEAD") return res.end();
  createReadStream(file).pipe(res);
}).listen(Number(port), "127.0.0.1", () => console.log(`serving on http://127.0.0.1:${port}/`));
}
