//! Installs the web client's npm packages when they are missing, so that `cargo run` on a fresh
//! clone serves a working page: the page imports the ESM builds of `@msgpack/msgpack` and of
//! `three` (the 3D view) from `web-client/node_modules/`, which `kitefest serve` serves as static files. The browser test's
//! driver (`playwright-core`, a devDependency) comes with the same install. This is the build
//! script of the `kitefest` package, the binary that serves the page, so it runs before the
//! binary and before this package's integration tests (`tests/browser.rs`) are compiled. The
//! server library only serves the directory it is configured with and needs no npm to build.
//!
//! Runs `npm ci` (exactly the versions of `package-lock.json`) when `@msgpack/msgpack` or
//! `three` is not installed, or when the lock file is newer than the installed tree. Cargo
//! re-runs this script only when `package.json` or `package-lock.json` change, or when an
//! installed library's `package.json` is gone (a deleted `node_modules/`).

use std::path::Path;
use std::process::Command;

fn main() {
    let manifest_dir = std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR");
    let web = Path::new(&manifest_dir).join("web-client");
    println!("cargo:rerun-if-changed=web-client/package.json");
    println!("cargo:rerun-if-changed=web-client/package-lock.json");
    println!("cargo:rerun-if-changed=web-client/node_modules/@msgpack/msgpack/package.json");
    println!("cargo:rerun-if-changed=web-client/node_modules/three/package.json");

    let lock = web.join("package-lock.json");
    let library = web.join("node_modules/@msgpack/msgpack/package.json");
    // The page's 3D view (three.js), also imported from node_modules/.
    let three = web.join("node_modules/three/package.json");
    // npm writes this copy of the lock into the tree at every install.
    let installed_lock = web.join("node_modules/.package-lock.json");
    let missing = !library.exists() || !three.exists();
    let stale = match (modified(&lock), modified(&installed_lock)) {
        (Some(l), Some(i)) => l > i,
        _ => true,
    };
    if !missing && !stale {
        return;
    }

    let npm = if cfg!(windows) { "npm.cmd" } else { "npm" };
    let output = Command::new(npm)
        .args(["ci", "--no-audit", "--no-fund"])
        .current_dir(&web)
        .output();
    match output {
        Ok(out) if out.status.success() => {
            // Cargo would see the install's fresh timestamp on the watched file as a change made
            // after this script started and run it (and rebuild this package) once more: date the
            // file back to the lock it was installed from.
            if let Some(t) = modified(&lock) {
                for watched in [&library, &three] {
                    let _ = std::fs::File::options()
                        .write(true)
                        .open(watched)
                        .and_then(|f| f.set_modified(t));
                }
            }
        }
        Ok(out) => panic!(
            "`npm ci` in web-client/ failed ({}); the web client needs its npm packages.\n{}{}",
            out.status,
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        ),
        Err(e) => panic!(
            "cannot run npm ({e}): the web client's packages (@msgpack/msgpack, three) are installed with \
             npm. Install Node.js and npm (Debian: `apt-get install nodejs npm`), or run \
             `npm ci` in web-client/ with them once, then build again."
        ),
    }
}

fn modified(path: &Path) -> Option<std::time::SystemTime> {
    std::fs::metadata(path).and_then(|m| m.modified()).ok()
}
