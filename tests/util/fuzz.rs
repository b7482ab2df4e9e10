//! Fuzzing the readers of files and streams: proptest cases made from a corpus of valid
//! inputs (tests/fuzz/<reader>/), mutated byte-wise, plus the format's own tokens.
//!
//! A reader under fuzz must never panic, hang or allocate without bound: for any bytes it
//! returns a value or a one-line error. Each fuzz test states its case count, so the time
//! it takes in the suite is fixed; a failing case is saved by proptest in
//! tests/<module>.proptest-regressions and becomes part of the suite.

use std::path::Path;

use proptest::prelude::*;

/// The files of tests/fuzz/`reader`/, sorted by name.
pub fn corpus(reader: &str) -> Vec<Vec<u8>> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fuzz")
        .join(reader);
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("the corpus {}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    assert!(!files.is_empty(), "the corpus {} is empty", dir.display());
    files.iter().map(|p| std::fs::read(p).unwrap()).collect()
}

/// Tokens that break text formats: quotes, brackets, separators, path and number edges.
#[rustfmt::skip]
pub const TOKENS: &[&str] = &[
    "\"", "'", "<", ">", "/>", "&", "&amp;", "\n", "\r", "\0", "=", ",", "[", "]", "{", "}",
    "../", "/", "%", "$(", "`", "nan", "inf", "-inf", "-0", "0", "-1", "1e308", "1e-308",
    "18446744073709551615", "9223372036854775807", "-9223372036854775808", "\u{feff}", "é",
];

/// One edit of a byte string.
#[derive(Clone, Debug)]
enum Edit {
    /// Set the byte at (position mod length) to a value.
    Set(usize, u8),
    /// Insert bytes at a position.
    Insert(usize, Vec<u8>),
    /// Delete a range (start, length).
    Delete(usize, usize),
    /// Copy a range (start, length) to a position.
    Duplicate(usize, usize, usize),
    /// Cut at a position.
    Truncate(usize),
}

fn apply(mut bytes: Vec<u8>, edit: &Edit) -> Vec<u8> {
    let len = bytes.len();
    let at = |p: usize| if len == 0 { 0 } else { p % (len + 1) };
    match edit {
        Edit::Set(p, v) if len > 0 => bytes[p % len] = *v,
        Edit::Set(..) => bytes.push(0),
        Edit::Insert(p, b) => {
            let p = at(*p);
            bytes.splice(p..p, b.iter().copied());
        }
        Edit::Delete(p, n) => {
            let p = at(*p).min(len);
            let end = (p + n).min(len);
            bytes.drain(p..end);
        }
        Edit::Duplicate(p, n, q) => {
            let p = at(*p).min(len);
            let end = (p + n).min(len);
            let piece: Vec<u8> = bytes[p..end].to_vec();
            let q = at(*q).min(len);
            bytes.splice(q..q, piece);
        }
        Edit::Truncate(p) => bytes.truncate(at(*p)),
    }
    bytes
}

fn edit(tokens: &'static [&'static str]) -> impl Strategy<Value = Edit> {
    let token = prop::sample::select(TOKENS.iter().chain(tokens).copied().collect::<Vec<_>>());
    prop_oneof![
        (any::<usize>(), any::<u8>()).prop_map(|(p, v)| Edit::Set(p, v)),
        (any::<usize>(), token).prop_map(|(p, t)| Edit::Insert(p, t.as_bytes().to_vec())),
        (any::<usize>(), prop::collection::vec(any::<u8>(), 1..16))
            .prop_map(|(p, b)| Edit::Insert(p, b)),
        (any::<usize>(), 1..64usize).prop_map(|(p, n)| Edit::Delete(p, n)),
        (any::<usize>(), 1..256usize, any::<usize>())
            .prop_map(|(p, n, q)| Edit::Duplicate(p, n, q)),
        any::<usize>().prop_map(Edit::Truncate),
    ]
}

/// Inputs made from `corpus`: a file of it with 1 to 8 edits (bytes set, inserted, deleted,
/// duplicated or cut; insertions drawn from [`TOKENS`] and the format's own `tokens`).
pub fn mutated(
    corpus: Vec<Vec<u8>>,
    tokens: &'static [&'static str],
) -> impl Strategy<Value = Vec<u8>> {
    (
        prop::sample::select(corpus),
        prop::collection::vec(edit(tokens), 1..=8),
    )
        .prop_map(|(seed, edits)| edits.iter().fold(seed, apply))
}
