//! Lexical path helpers shared by the writers that store paths relative to their own file
//! (the app's project file, assembled `study.json` files): normalising, relativising, and the
//! folder a file's relative paths are relative to.

use std::path::{Component, Path, PathBuf};

/// `path` made absolute against the working folder and with `.` and `..` removed lexically
/// (the file need not exist).
pub fn normalised(path: &Path) -> PathBuf {
    let abs = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
    let mut out = PathBuf::new();
    for c in abs.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir => {
                out.pop();
            }
            c => out.push(c),
        }
    }
    out
}

/// `target` relative to the folder `base` (both normalised), climbing with `..` where
/// needed; `target` itself when they share no root (another drive).
pub fn relative_to(target: &Path, base: &Path) -> PathBuf {
    let (t, b) = (normalised(target), normalised(base));
    let (tc, bc): (Vec<_>, Vec<_>) = (t.components().collect(), b.components().collect());
    let common = tc.iter().zip(&bc).take_while(|(x, y)| x == y).count();
    if common == 0 {
        return t;
    }
    let mut rel: PathBuf = bc[common..].iter().map(|_| Component::ParentDir).collect();
    rel.extend(&tc[common..]);
    rel
}

/// The folder a file's relative paths are relative to (`.` for a bare file name).
pub fn folder_of(path: &Path) -> PathBuf {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    }
}
