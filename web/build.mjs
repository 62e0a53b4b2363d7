// Bundle the viewer (three.js included) into the Python package's page folder.
import { build } from "esbuild";

await build({
  entryPoints: ["src/viewer.js"],
  bundle: true,
  minify: true,
  format: "esm",
  target: "es2020",
  legalComments: "linked",
  outfile: "../src/papilio/viewer_page/viewer.js",
});
