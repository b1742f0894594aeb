//! A set split into shards for a cluster: shard K of N holds every N-th
//! material by name, starting with the K-th (`batch fit --shard`, `eval
//! --shard`).

use super::error::{FormatError, Result};
use super::ubofab::list_materials;
use std::fmt;
use std::path::{Path, PathBuf};

/// Shard `index` (1-based) of `count`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// Which shard, 1 ..= count.
    pub index: usize,
    /// How many shards.
    pub count: usize,
}

impl Shard {
    /// The whole set as one shard.
    pub const ALL: Self = Self { index: 1, count: 1 };

    /// The items of this shard: every `count`-th of `items`, starting with the
    /// `index`-th.
    #[must_use]
    pub fn pick<T: Clone>(&self, items: &[T]) -> Vec<T> {
        items
            .iter()
            .skip(self.index - 1)
            .step_by(self.count)
            .cloned()
            .collect()
    }
}

impl std::str::FromStr for Shard {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        let bad = || format!("expected K/N with 1 <= K <= N (e.g. 2/8), got {s:?}");
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count) = (
            k.trim().parse::<usize>().map_err(|_| bad())?,
            n.trim().parse::<usize>().map_err(|_| bad())?,
        );
        if index == 0 || index > count {
            return Err(bad());
        }
        Ok(Self { index, count })
    }
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// The material folders of `shard` of the set in `set` (sorted by name).
pub fn shard_materials(set: &Path, shard: Shard) -> Result<Vec<PathBuf>> {
    let all = list_materials(set)?;
    if all.is_empty() {
        return Err(FormatError::invalid(
            set,
            "no material folders (matXXXX with a _pan.exr) in this set",
        ));
    }
    Ok(shard.pick(&all))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_cover_every_material_once() {
        let items: Vec<usize> = (0..10).collect();
        let mut seen: Vec<usize> = (1..=3)
            .flat_map(|k| Shard { index: k, count: 3 }.pick(&items))
            .collect();
        assert_eq!(Shard { index: 2, count: 3 }.pick(&items), vec![1, 4, 7]);
        seen.sort_unstable();
        assert_eq!(seen, items);
        assert_eq!(Shard::ALL.pick(&items), items);
    }

    #[test]
    fn shard_parses_and_refuses() {
        assert_eq!("2/8".parse::<Shard>(), Ok(Shard { index: 2, count: 8 }));
        assert_eq!("2/8".parse::<Shard>().unwrap().to_string(), "2/8");
        for bad in ["0/2", "3/2", "2", "a/b", "1/0", ""] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
    }
}
