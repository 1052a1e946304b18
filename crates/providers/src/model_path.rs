//! Where the default local model lives.
//!
//! `scripts/setup-local-model.sh` writes Gemma 3 270M (Q4_K_M) to
//! `.cache/models/gemma-3-270m-q4_k_m.gguf` under the workspace root. [`default_model_path`]
//! finds it: the environment variable `GRASPGRAPH_MODEL` when set, else that cache path in the
//! nearest folder at or above the current directory that has it, else that cache path under the
//! workspace root this crate was built in (found through `CARGO_MANIFEST_DIR` at build time),
//! which is also the path error messages name when the file is missing.

use std::path::{Path, PathBuf};

/// Environment variable naming a GGUF file to use instead of the default model.
pub const MODEL_ENV_VAR: &str = "GRASPGRAPH_MODEL";
/// The default model's path relative to the workspace root.
pub const DEFAULT_MODEL_RELATIVE_PATH: &str = ".cache/models/gemma-3-270m-q4_k_m.gguf";
/// The default model file's size in bytes (how the setup script knows it is complete).
pub const DEFAULT_MODEL_BYTES: u64 = 253_113_024;

/// The local model's path (see the module documentation for the search order).
pub fn default_model_path() -> PathBuf {
    if let Some(path) = std::env::var_os(MODEL_ENV_VAR).filter(|path| !path.is_empty()) {
        return PathBuf::from(path);
    }
    if let Ok(current) = std::env::current_dir()
        && let Some(found) = current
            .ancestors()
            .map(|folder| folder.join(DEFAULT_MODEL_RELATIVE_PATH))
            .find(|candidate| candidate.is_file())
    {
        return found;
    }
    build_workspace_root().join(DEFAULT_MODEL_RELATIVE_PATH)
}

/// The workspace root this crate was compiled in (`crates/providers/../..`).
fn build_workspace_root() -> PathBuf {
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    manifest
        .parent()
        .and_then(Path::parent)
        .unwrap_or(manifest)
        .to_path_buf()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn build_root_holds_the_workspace_manifest() {
        assert!(build_workspace_root().join("Cargo.toml").is_file());
        assert!(build_workspace_root().join("crates/providers").is_dir());
    }

    #[test]
    fn default_path_ends_in_the_cache_file_unless_overridden() {
        let path = default_model_path();
        if std::env::var_os(MODEL_ENV_VAR).is_none() {
            assert!(
                path.ends_with(DEFAULT_MODEL_RELATIVE_PATH),
                "{}",
                path.display()
            );
        }
    }
}
