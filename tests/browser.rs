//! The web client in a real browser: headless Chromium (Debian's `chromium` package), driven by
//! `tests/browser/e2e.mjs` with `playwright-core` (a devDependency of `web-client/`, installed by
//! this package's build script, `build.rs`). The test starts `kitefest serve` on a free loopback
//! port, loads the page as a pilot, and asserts that
//! - the page runs without script errors,
//! - the canvas draws the pilot's kite: its colour covers pixels in a screenshot with only that
//!   kite drawn that it does not cover in a screenshot of the same moment with no kite drawn
//!   (other kites may share its colour, so they are left out of both),
//! - holding the reel-out key lengthens the line the HUD shows, and the reel-in key shortens it.
//!
//! Screenshots are left in the test's target temporary directory (`browser-*.png`).
//! Set `KITEFEST_CHROMIUM` to use another Chromium binary.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Kills the child process when the test ends, passing or not.
struct KillOnDrop(Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Starts `kitefest serve` on a free port and returns it with the page URL it prints.
fn start_server() -> (KillOnDrop, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_kitefest"))
        .args(["serve", "--addr", "127.0.0.1:0"])
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("start kitefest serve");
    let stdout = child.stdout.take().expect("piped stdout");
    let guard = KillOnDrop(child);
    let mut lines = BufReader::new(stdout);
    let mut first = String::new();
    lines
        .read_line(&mut first)
        .expect("read the server's first line");
    // Keep draining stdout so that a later print of the server never meets a closed pipe.
    std::thread::spawn(move || {
        for line in lines.lines().map_while(Result::ok) {
            eprintln!("server: {line}");
        }
    });
    let url = first
        .trim()
        .strip_prefix("kitefest listening on ")
        .unwrap_or_else(|| panic!("unexpected first line from kitefest serve: {first:?}"))
        .to_string();
    assert!(
        url.starts_with("http://127.0.0.1:"),
        "server URL {url:?} is not on loopback"
    );
    (guard, url)
}

/// Runs the browser script; returns its JSON report.
fn run_browser(url: &str, out_dir: &Path) -> serde_json::Value {
    let chromium =
        std::env::var("KITEFEST_CHROMIUM").unwrap_or_else(|_| "/usr/bin/chromium".into());
    assert!(
        Path::new(&chromium).exists(),
        "no Chromium at {chromium}: install Debian's `chromium` package (or set KITEFEST_CHROMIUM)"
    );
    let driver = repo_root().join("web-client/node_modules/playwright-core/package.json");
    assert!(
        driver.exists(),
        "playwright-core is not installed in web-client/node_modules (the kitefest package's \
         build script, build.rs, runs `npm ci` there; run it by hand if the build had no npm)"
    );
    let mut child = Command::new("node")
        .arg(repo_root().join("tests/browser/e2e.mjs"))
        .arg(url)
        .arg(out_dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("run node (Debian: `apt-get install nodejs`)");
    let stdout = child.stdout.take().expect("piped stdout");
    let mut guard = KillOnDrop(child);
    // The script has its own timeouts; this bounds a hung browser.
    let deadline = Instant::now() + Duration::from_secs(180);
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut BufReader::new(stdout), &mut s).map(|_| s)
    });
    let status = loop {
        if let Some(status) = guard.0.try_wait().expect("wait for node") {
            break status;
        }
        assert!(
            Instant::now() < deadline,
            "the browser script did not finish within 180 s"
        );
        std::thread::sleep(Duration::from_millis(100));
    };
    let out = reader
        .join()
        .expect("reader thread")
        .expect("read script output");
    let line = out.lines().last().unwrap_or("");
    let report: serde_json::Value = serde_json::from_str(line)
        .unwrap_or_else(|e| panic!("browser script printed no JSON report ({e}): {out}"));
    assert!(status.success(), "browser script failed: {report:#}");
    report
}

/// Decodes a PNG into (width, height, RGBA bytes).
fn read_png(path: &Path) -> (u32, u32, Vec<u8>) {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("open {path:?}: {e}"));
    let mut decoder = png::Decoder::new(file);
    decoder.set_transformations(png::Transformations::EXPAND);
    let mut reader = decoder.read_info().expect("PNG header");
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).expect("PNG frame");
    buf.truncate(info.buffer_size());
    let channels = match info.color_type {
        png::ColorType::Rgba => 4,
        png::ColorType::Rgb => 3,
        other => panic!("unexpected screenshot colour type {other:?}"),
    };
    let rgba = buf
        .chunks_exact(channels)
        .flat_map(|p| [p[0], p[1], p[2], if channels == 4 { p[3] } else { 255 }])
        .collect();
    (info.width, info.height, rgba)
}

fn parse_hex_color(s: &str) -> [u8; 3] {
    let h = s.strip_prefix('#').unwrap_or(s);
    assert_eq!(h.len(), 6, "kite colour {s:?} is not #rrggbb");
    let c = |i: usize| u8::from_str_radix(&h[i..i + 2], 16).expect("hex colour");
    [c(0), c(2), c(4)]
}

/// Pixels within `tol` of `color` in every channel.
fn count_color(rgba: &[u8], color: [u8; 3], tol: u8) -> usize {
    rgba.chunks_exact(4)
        .filter(|p| (0..3).all(|i| p[i].abs_diff(color[i]) <= tol))
        .count()
}

#[test]
fn page_draws_the_pilots_kite_and_reel_keys_change_the_line_length() {
    let out_dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    let (_server, url) = start_server();
    let report = run_browser(&url, &out_dir);

    let errors = report["pageErrors"].as_array().expect("pageErrors");
    assert!(errors.is_empty(), "script errors in the page: {errors:?}");
    let console_errors = report["consoleErrors"].as_array().expect("consoleErrors");
    assert!(
        console_errors.is_empty(),
        "console errors in the page: {console_errors:?}"
    );

    let color = parse_hex_color(
        report["ownKite"]["color"]
            .as_str()
            .expect("own kite colour"),
    );
    let (w1, h1, without) = read_png(Path::new(report["withoutKites"].as_str().unwrap()));
    let (w2, h2, with) = read_png(Path::new(report["withKites"].as_str().unwrap()));
    assert_eq!((w1, h1), (w2, h2), "screenshots differ in size");
    let tol = 6;
    let (n_without, n_with) = (
        count_color(&without, color, tol),
        count_color(&with, color, tol),
    );
    eprintln!(
        "kite colour {color:?}: {n_with} pixels with the pilot's kite drawn, {n_without} without"
    );
    // The festival's pilot kite (0.8 m x 1.2 m on a 20 m line) covers about 200 pixels of this
    // 1000 x 700 view; 15 is well above anti-aliasing noise and well below a drawn kite.
    assert!(
        n_with >= n_without + 15,
        "the pilot's kite (colour {color:?}) is not drawn: {n_with} pixels of its colour with \
         it drawn, {n_without} without; screenshots in {out_dir:?}"
    );

    let before = report["lineBeforeM"].as_f64().expect("line length before");
    let after_out = report["lineAfterReelOutM"]
        .as_f64()
        .expect("after reel out");
    let after_in = report["lineAfterReelInM"].as_f64().expect("after reel in");
    eprintln!("HUD line length: {before} m, after reel-out key {after_out} m, after reel-in key {after_in} m");
    // Two seconds at the client's 3 m/s reel rate; the server may clamp the rate or the length,
    // so only a clear change in the right direction is asserted.
    assert!(
        after_out > before + 0.5,
        "reel-out key: line {before} m -> {after_out} m"
    );
    assert!(
        after_in < after_out - 0.5,
        "reel-in key: line {after_out} m -> {after_in} m"
    );
}

/// The page's modules under node's test runner (`web-client/test/`): the snapshot payload
/// decoder against the golden bytes of the protocol tests (a keyframe decodes to the example
/// kite, a delta moves it by its one changed word, a missing baseline or a truncated payload is
/// refused) and the display interpolation (lerp, short-way slerp, the 100 ms delay).
#[test]
fn web_client_modules_decode_golden_payloads_and_interpolate() {
    let out = Command::new("node")
        .arg("--test")
        .arg(repo_root().join("web-client/test/"))
        .output()
        .expect("run node (Debian: `apt-get install nodejs`)");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "node --test failed:\n{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        text.contains("# fail 0") && !text.contains("# pass 0"),
        "node ran no web-client test:\n{text}"
    );
}
