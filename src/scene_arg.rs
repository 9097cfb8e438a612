//! `--scene` of `sim` and `bench`: a scene file, or the name of a built-in scene
//! (`festival`, `thesis-single`, ...: a file of the repository's `server/scenes/`).

use std::path::{Path, PathBuf};

use kitefest_server::config::DEFAULT_SCENE_DIR;
use kitefest_server::sim::Scene;

/// Help line shared by every `--scene`.
pub const HELP: &str = "Scene: a TOML file, or a built-in scene's name (festival, thesis-single, \
                        thesis-single-table, ...; the files of server/scenes/)";

/// The file `arg` names: itself when it exists, else the built-in scene of that name.
pub fn resolve(arg: &Path) -> anyhow::Result<PathBuf> {
    if arg.exists() {
        return Ok(arg.to_path_buf());
    }
    let bare = arg.components().count() == 1 && arg.extension().is_none();
    let built_in = Path::new(DEFAULT_SCENE_DIR)
        .join(arg)
        .with_extension("toml");
    if bare && built_in.is_file() {
        return Ok(built_in);
    }
    anyhow::bail!(
        "--scene {}: no such file, and no built-in scene of that name (built-in: {})",
        arg.display(),
        built_in_names().join(", ")
    )
}

/// Reads and validates the scene `arg` names.
pub fn load(arg: &Path) -> anyhow::Result<Scene> {
    Ok(Scene::from_file(&resolve(arg)?)?)
}

fn built_in_names() -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(DEFAULT_SCENE_DIR)
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let p = e.path();
            (p.extension()? == "toml").then(|| p.file_stem()?.to_str().map(str::to_string))?
        })
        .collect();
    names.sort();
    names
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_built_in_name_finds_its_file_and_an_unknown_one_lists_the_names() {
        let p = resolve(Path::new("festival")).expect("festival is built in");
        assert!(
            p.ends_with("festival.toml") && p.is_file(),
            "{}",
            p.display()
        );
        let e = resolve(Path::new("no-such-scene")).unwrap_err().to_string();
        assert!(
            e.contains("no-such-scene") && e.contains("thesis-single"),
            "{e}"
        );
        // a path that does not exist is not taken for a name
        assert!(resolve(Path::new("dir/festival")).is_err());
    }
}
