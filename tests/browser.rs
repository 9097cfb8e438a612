//! The web client in a real browser: headless Chromium (Debian's `chromium` package), driven by
//! `tests/browser/e2e.mjs` with `playwright-core` (a devDependency of `web-client/`, installed by
//! this package's build script, `build.rs`). The test starts `kitefest serve` on a free loopback
//! port, loads the page as a pilot that asks for a colour, and asserts, by pixels and by the
//! page's own state, that
//! - the page runs without script errors,
//! - the server gave the pilot the colour it asked for (`hello.color`), and the 3D view draws
//!   the pilot's kite in it: pixels of its hue, shaded or not, that a screenshot of the same
//!   moment with no kite drawn does not have (other kites are left out of both),
//! - holding the on-screen reel-out button lengthens the line the HUD shows, reel-in shortens it,
//! - the overview camera has every kite of the festival inside its frame,
//! - `/?room=thesis-single` joins that room, once; picking another room in the picker does not
//!   join it, the join button then does, once, and the URL follows; the picker lists each
//!   room's description and whether it has SPH wind,
//! - in that SPH room the snapshots carry one speed per wind particle (`wind_speeds`), spread
//!   by the sail; the particles are drawn in several colours of the speed ramp and the legend
//!   names the ambient 8 m/s,
//! - at 390x844 with the room picker and the help open, no two panels overlap, the page allows
//!   the browser's zoom and the status is an `aria-live` region.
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

/// Runs the browser script's `scenario`; returns its JSON report.
fn run_browser(url: &str, out_dir: &Path, scenario: &str) -> serde_json::Value {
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
        .arg(scenario)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("run node (Debian: `apt-get install nodejs`)");
    let stdout = child.stdout.take().expect("piped stdout");
    let mut guard = KillOnDrop(child);
    // The script has its own timeouts; this bounds a hung browser (software rendering on a
    // loaded machine draws a frame or two per second).
    let deadline = Instant::now() + Duration::from_secs(420);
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
            "the browser script did not finish within 420 s"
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

/// Hue (degrees), saturation and value (0..1) of an RGB colour.
fn hsv(c: [u8; 3]) -> (f32, f32, f32) {
    let [r, g, b] = c.map(|v| v as f32 / 255.0);
    let max = r.max(g).max(b);
    let min = r.min(g).min(b);
    let d = max - min;
    let h = if d == 0.0 {
        0.0
    } else if max == r {
        60.0 * ((g - b) / d).rem_euclid(6.0)
    } else if max == g {
        60.0 * ((b - r) / d + 2.0)
    } else {
        60.0 * ((r - g) / d + 4.0)
    };
    (h, if max > 0.0 { d / max } else { 0.0 }, max)
}

/// Pixels of `color`'s hue (within 12 degrees), clearly coloured (saturation over 0.4) and not
/// in deep shadow: a shaded sail keeps its hue while lighting changes its brightness.
fn count_hue(rgba: &[u8], color: [u8; 3]) -> usize {
    let (h0, _, _) = hsv(color);
    rgba.chunks_exact(4)
        .filter(|p| {
            let (h, s, v) = hsv([p[0], p[1], p[2]]);
            let dh = (h - h0).abs();
            dh.min(360.0 - dh) <= 12.0 && s > 0.4 && v > 0.2
        })
        .count()
}

/// Fails on script or console errors of the page.
fn assert_no_page_errors(report: &serde_json::Value) {
    let errors = report["pageErrors"].as_array().expect("pageErrors");
    assert!(errors.is_empty(), "script errors in the page: {errors:?}");
    let console_errors = report["consoleErrors"].as_array().expect("consoleErrors");
    assert!(
        console_errors.is_empty(),
        "console errors in the page: {console_errors:?}"
    );
}

#[test]
fn page_draws_the_kite_in_its_colour_frames_the_festival_reels_by_buttons_and_fits_a_phone() {
    let out_dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    let (_server, url) = start_server();
    let report = run_browser(&url, &out_dir, "main");
    assert_no_page_errors(&report);

    // The colour asked for in the hello is the kite's, and it is drawn.
    let asked = report["askedColor"].as_str().expect("asked colour");
    let given = report["ownKite"]["color"]
        .as_str()
        .expect("own kite colour");
    assert_eq!(
        given, asked,
        "the server did not give the pilot the colour it asked for"
    );
    let color = parse_hex_color(given);
    let (w1, h1, without) = read_png(Path::new(report["withoutKites"].as_str().unwrap()));
    let (w2, h2, with) = read_png(Path::new(report["withKites"].as_str().unwrap()));
    assert_eq!((w1, h1), (w2, h2), "screenshots differ in size");
    let (n_without, n_with) = (count_hue(&without, color), count_hue(&with, color));
    eprintln!(
        "kite colour {color:?}: {n_with} pixels of its hue with the pilot's kite drawn, {n_without} without"
    );
    // The festival's pilot kite (0.8 m x 1.2 m on a 20 m line) covers about 200 pixels of this
    // 1000 x 700 view; 15 is well above anti-aliasing noise and well below a drawn kite.
    assert!(
        n_with >= n_without + 15,
        "the pilot's kite (colour {color:?}) is not drawn: {n_with} pixels of its hue with \
         it drawn, {n_without} without; screenshots in {out_dir:?}"
    );

    // The on-screen buttons reel the line.
    let before = report["lineBeforeM"].as_f64().expect("line length before");
    let after_out = report["lineAfterReelOutM"]
        .as_f64()
        .expect("after reel out");
    let after_in = report["lineAfterReelInM"].as_f64().expect("after reel in");
    eprintln!("HUD line out: {before} m, after the reel-out button {after_out} m, after reel-in {after_in} m");
    // Three seconds at the client's 3 m/s reel rate; the server may clamp the rate or the length,
    // so only a clear change in the right direction is asserted.
    assert!(
        after_out > before + 0.5,
        "reel-out button: line {before} m -> {after_out} m"
    );
    assert!(
        after_in < after_out - 0.5,
        "reel-in button: line {after_out} m -> {after_in} m"
    );

    // The overview frames every kite of the festival (8 in the built-in scene, plus ours).
    let overview = &report["overview"];
    assert_eq!(overview["mode"], "overview", "{overview:#}");
    let kites = overview["kites"].as_array().expect("overview kites");
    assert!(
        kites.len() >= 8,
        "only {} kites in the festival",
        kites.len()
    );
    let outside: Vec<_> = kites.iter().filter(|k| k["inside"] != true).collect();
    assert!(
        outside.is_empty(),
        "kites outside the overview camera's frame: {outside:?}"
    );

    // The room in the URL is the room joined, once; picking does not join; the button does.
    let first = &report["firstJoin"];
    assert_eq!(first["welcomes"], 1, "{first:#}");
    assert!(
        first["url"].as_str().unwrap().contains("room=festival"),
        "{first:#}"
    );
    let r = &report["urlRoom"];
    assert_eq!(r["room"], "thesis-single", "{r:#}");
    assert_eq!(r["welcomes"], 1, "joined more than once: {r:#}");
    assert_eq!(r["joinsAsked"], 1, "{r:#}");
    assert_eq!(r["joinHidden"], true, "the join form stays after joining");
    let list = r["roomList"].as_array().expect("room_list in the welcome");
    let single = list
        .iter()
        .find(|x| x["name"] == "thesis-single")
        .expect("thesis-single listed");
    assert_eq!(single["sph_wind"], true, "{single}");
    assert!(
        list.iter()
            .any(|x| x["name"] == "festival" && x["sph_wind"] == false),
        "{list:?}"
    );
    let picker: Vec<&str> = r["picker"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| o.as_str().unwrap())
        .collect();
    assert!(
        picker.contains(&"thesis-single (SPH wind)") && picker.contains(&"festival"),
        "{picker:?}"
    );
    let description = single["description"].as_str().unwrap();
    assert!(!description.is_empty());
    assert!(
        r["description"].as_str().unwrap().contains(description),
        "the picker does not show the room's description: {r:#}"
    );
    // The SPH room's particles carry speeds (the snapshot's `wind_speeds`), one per particle,
    // spread by the sail; the page colours them by speed and shows what each colour means.
    let w = &report["windSpeeds"];
    assert_eq!(w["speeds"], w["particles"], "one speed per particle: {w:#}");
    assert_eq!(w["drawn"], w["particles"], "{w:#}");
    let (lo, hi) = (w["minMs"].as_f64().unwrap(), w["maxMs"].as_f64().unwrap());
    assert!(
        hi - lo >= 0.5 && w["distinctSpeeds"].as_u64().unwrap() >= 3,
        "{w:#}"
    );
    assert_eq!(w["speedsShown"], true, "{w:#}");
    assert!(
        w["distinctColours"].as_u64().unwrap() >= 3,
        "particles of different speeds must get different colours: {w:#}"
    );
    assert_eq!(
        w["legendHidden"], false,
        "no legend with the particles: {w:#}"
    );
    let legend = w["legendText"].as_str().unwrap();
    assert!(
        legend.contains("m/s") && legend.contains("8.0"),
        "the legend names the ambient 8 m/s: {legend}"
    );
    let picked = &report["afterPick"];
    assert_eq!(
        picked["room"], "thesis-single",
        "picking joined: {picked:#}"
    );
    assert_eq!(picked["joinsAsked"], 1, "picking joined: {picked:#}");
    let joined = &report["afterJoin"];
    assert_eq!(joined["room"], "festival", "{joined:#}");
    assert_eq!(
        joined["joinsAsked"], 2,
        "the join button joined more than once: {joined:#}"
    );
    assert!(
        joined["url"].as_str().unwrap().contains("room=festival"),
        "{joined:#}"
    );

    // A phone: no two panels overlap, browser zoom allowed, status announced.
    let phone = &report["phone"];
    let boxes = phone["boxes"].as_object().expect("panel boxes");
    for id in ["bar", "join", "hud", "help", "touch", "status"] {
        assert!(
            boxes.contains_key(id),
            "panel {id} not shown at 390x844: {phone:#}"
        );
    }
    let rect = |v: &serde_json::Value| {
        ["x", "y", "w", "h"].map(|k| v[k].as_f64().expect("box coordinate"))
    };
    let names: Vec<&String> = boxes.keys().collect();
    for (i, a) in names.iter().enumerate() {
        let [ax, ay, aw, ah] = rect(&boxes[a.as_str()]);
        assert!(
            ax >= 0.0 && ay >= 0.0 && ax + aw <= 390.5 && ay + ah <= 844.5,
            "{a} leaves the 390x844 screen: {phone:#}"
        );
        for b in &names[i + 1..] {
            let [bx, by, bw, bh] = rect(&boxes[b.as_str()]);
            let overlap = ax < bx + bw && bx < ax + aw && ay < by + bh && by < ay + ah;
            assert!(!overlap, "{a} and {b} overlap at 390x844: {phone:#}");
        }
    }
    let meta = phone["meta"].as_str().unwrap();
    assert!(
        !meta.contains("user-scalable=no"),
        "browser zoom blocked: {meta}"
    );
    assert_eq!(phone["statusLive"], "polite");
}

/// Names are made unique in a room by the server ("twin", "twin 2"), and the page shows the
/// name it was given (welcome.name).
#[test]
fn a_second_tab_with_the_same_name_gets_a_unique_name() {
    let out_dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    let (_server, url) = start_server();
    let report = run_browser(&url, &out_dir, "unique-name");
    assert_no_page_errors(&report);
    let (a, b) = (&report["first"], &report["second"]);
    let (na, nb) = (
        a["welcomeName"]
            .as_str()
            .expect("welcome.name of the first tab"),
        b["welcomeName"]
            .as_str()
            .expect("welcome.name of the second tab"),
    );
    assert_eq!(na, "twin", "{report:#}");
    assert_ne!(na, nb, "two pilots named alike: {report:#}");
    assert!(nb.starts_with("twin"), "{report:#}");
    assert_eq!(
        b["kiteName"], nb,
        "the second kite's label is not its unique name"
    );
    assert!(
        b["who"].as_str().unwrap().contains(nb),
        "the page does not show the given name: {report:#}"
    );
}

/// The page's modules under node's test runner (`web-client/test/`): the snapshot payload
/// decoder against the golden bytes of the protocol tests (a keyframe decodes to the example
/// kite, a delta moves it by its one changed word, a missing baseline or a truncated payload is
/// refused), the display interpolation (lerp, short-way slerp, the 100 ms delay) and the
/// overview camera (8 and 200 kites inside its frame at 1280x800 and 390x844).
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
