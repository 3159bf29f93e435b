// Unit tests of serve.mjs's Range parsing and routing: node --test tests/foxglove/serve.test.mjs
import { test } from "node:test";
import assert from "node:assert/strict";
import { range, resolve } from "./serve.mjs";

test("byte ranges: closed, open-ended, suffix, clipped", () => {
  assert.deepEqual(range("bytes=0-9", 100), [0, 9]);
  assert.deepEqual(range("bytes=90-", 100), [90, 99]);
  assert.deepEqual(range("bytes=-10", 100), [90, 99]);
  assert.deepEqual(range("bytes=95-200", 100), [95, 99]);
});

test("unsatisfiable or malformed ranges are refused", () => {
  assert.equal(range("bytes=100-", 100), null);
  assert.equal(range("bytes=9-0", 100), null);
  assert.equal(range("bytes=-", 100), null);
  assert.equal(range("items=0-9", 100), null);
  assert.equal(range("bytes=0-9,20-29", 100), null);
});

test("nothing outside the served roots", () => {
  const roots = { modules: "/m", layout: "/l.json", bag: "/b.mcap" };
  assert.equal(resolve("/etc/passwd", roots), undefined);
  assert.equal(resolve("/node_modules/../../etc/passwd", roots), undefined);
  assert.equal(resolve("/node_modules/a/../../../etc/passwd", roots), undefined);
  assert.equal(resolve("/node_modules/react/package.json", roots), "/m/react/package.json");
  assert.equal(resolve("/bag.mcap", roots), "/b.mcap");
  assert.equal(resolve("/layout.json", roots), "/l.json");
  assert.ok(resolve("/", roots).endsWith("index.html"));
});
