// Bundle the viewer (three.js included) into the Python package's page folder:
//   node build.mjs            writes src/papilio/outputs/viewer_page/viewer.js (make viewer)
//   node build.mjs OUT.js     writes OUT.js instead (the tests compare it with the shipped one)
import { build } from "esbuild";

const here = (path) => new URL(path, import.meta.url).pathname;  // run from any folder
const outfile = process.argv[2] ?? here("../src/papilio/outputs/viewer_page/viewer.js");

await build({
  entryPoints: [here("src/viewer.js")],
  bundle: true,
  minify: true,
  format: "esm",
  target: "es2020",
  legalComments: "linked",
  banner: { js: "// GENERATED from web/src/viewer.js by web/build.mjs (make viewer): do not edit" },
  outfile,
});
