//! The Python that tests run: a virtual environment under the target directory
//! (`<target>/tmp/pyenv`) holding the packages of `tests/python/requirements.txt`. The first
//! test that needs it makes it; later runs reuse it until the requirements change. A lock file
//! beside it keeps test processes that start together from making it at the same time.
//!
//! Needs `python3` with its `venv` module (Debian: `python3-venv`), or with `pip` to fill a
//! virtual environment made without pip (Debian: `python3-pip`), and pip must reach the Python
//! package index (or the mirror pip is configured for).

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

const REQUIREMENTS_FILE: &str =
    concat!(env!("CARGO_MANIFEST_DIR"), "/tests/python/requirements.txt");
/// Its content when this test was built: the stamp a finished environment keeps.
const REQUIREMENTS: &str = include_str!("../python/requirements.txt");

/// The environment's interpreter, made on first use; panics with the reason when it cannot be.
pub fn python() -> &'static Path {
    static PYTHON: OnceLock<Result<PathBuf, String>> = OnceLock::new();
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("pyenv");
    match PYTHON.get_or_init(|| prepare(&dir)) {
        Ok(python) => python,
        Err(why) => panic!("no Python environment for the tests: {why}"),
    }
}

fn interpreter(dir: &Path) -> PathBuf {
    if cfg!(windows) {
        dir.join("Scripts").join("python.exe")
    } else {
        dir.join("bin").join("python")
    }
}

fn prepare(dir: &Path) -> Result<PathBuf, String> {
    let parent = dir
        .parent()
        .expect("the environment has a parent directory");
    std::fs::create_dir_all(parent).map_err(|e| format!("creating {}: {e}", parent.display()))?;
    let lock_path = dir.with_extension("lock");
    let lock = File::options()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&lock_path)
        .map_err(|e| format!("opening {}: {e}", lock_path.display()))?;
    // Held until this function returns: another process waits here, then finds it made.
    lock.lock()
        .map_err(|e| format!("locking {}: {e}", lock_path.display()))?;

    let python = interpreter(dir);
    let stamp = dir.join("requirements.installed");
    if python.exists() && std::fs::read_to_string(&stamp).is_ok_and(|s| s == REQUIREMENTS) {
        return Ok(python);
    }
    // Missing, half made (an earlier attempt failed) or made for other requirements.
    remove(dir)?;
    let (mut pip, which_pip) = match run(Command::new("python3").arg("-m").arg("venv").arg(dir)) {
        Ok(()) => {
            let mut pip = Command::new(&python);
            pip.args(["-m", "pip"]);
            (pip, "the environment's pip")
        }
        Err(with_pip) => {
            // Debian's python3 without python3-venv has no ensurepip: make the environment
            // without pip and install into it with the system's pip.
            remove(dir)?;
            run(Command::new("python3")
                .args(["-m", "venv", "--without-pip"])
                .arg(dir))
            .map_err(|e| format!("`python3 -m venv` failed: {with_pip}\n{e}"))?;
            let mut pip = Command::new("python3");
            pip.args(["-m", "pip", "--python"]).arg(&python);
            (
                pip,
                "python3's own pip, as its venv module has none (without pip, install Debian's \
                 python3-venv or python3-pip)",
            )
        }
    };
    pip.args([
        "install",
        "--disable-pip-version-check",
        "--no-input",
        "--quiet",
        "--retries",
        "2",
        "--timeout",
        "30",
        "--requirement",
        REQUIREMENTS_FILE,
    ]);
    run(&mut pip).map_err(|e| {
        format!(
            "pip could not install {REQUIREMENTS_FILE} into {}: {e}\n\
             It needs to reach the Python package index (or the mirror set with PIP_INDEX_URL). \
             The pip used was {which_pip}.",
            dir.display()
        )
    })?;
    std::fs::write(&stamp, REQUIREMENTS)
        .map_err(|e| format!("writing {}: {e}", stamp.display()))?;
    Ok(python)
}

fn remove(dir: &Path) -> Result<(), String> {
    match std::fs::remove_dir_all(dir) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(format!("removing {}: {e}", dir.display())),
    }
}

/// Runs `cmd`; on failure, its command line, status and output.
fn run(cmd: &mut Command) -> Result<(), String> {
    let line = format!("{cmd:?}");
    let out = cmd.output().map_err(|e| {
        format!(
            "cannot run {line}: {e} (is Python 3 installed? Debian: \
             `apt-get install python3 python3-venv`)"
        )
    })?;
    if out.status.success() {
        return Ok(());
    }
    Err(format!(
        "{line} exited with {}:\n{}{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    ))
}
