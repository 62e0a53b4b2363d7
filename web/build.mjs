// Bundle the viewer (three.js included) into the Python package's page folder.
import { build } from "esbuild";

const here = (path) => new URL(path, import.meta.url).pathname;  // run from any folder

await build({
  entryPoints: [here("src/viewer.js")],
  bundle: true,
  minify: true,
  format: "esm",
  target: "es2020",
  legalComments: "linked",
  outfile: here("../src/papilio/viewer_page/viewer.js"),
});
