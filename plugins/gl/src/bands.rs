//! What the CPU's line rasterisers (`strand_raster.rs`, `wide_lines.rs`) share: sorting
//! items into bands of rows, and floor and ceiling without libm.

/// Sorts `items` into bands of `band_rows` rows by a counting sort: `rows` gives the
/// first and last row an item touches (within `0 .. bands · band_rows`), and the item
/// goes, as `entry(index, item)`, into every band those rows touch (none where `first >
/// last`). Within a band the
/// entries keep the items' order (the hair pass blends back to front in it). Returns
/// each band's start in `out` (`bands + 1` of them); `out` is refilled, `placeholder`
/// standing in until each slot is written.
pub(crate) fn sort_into_bands<T, U: Clone>(
    items: &[T],
    bands: usize,
    band_rows: usize,
    rows: impl Fn(&T) -> (i32, i32),
    entry: impl Fn(usize, &T) -> U,
    placeholder: U,
    out: &mut Vec<U>,
) -> Vec<usize> {
    // An item whose rows are empty (`lo > hi`) goes to no band.
    let touches = |item: &T| {
        let (lo, hi) = rows(item);
        lo <= hi
    };
    let span = |item: &T| {
        let (lo, hi) = rows(item);
        (lo.max(0) as usize / band_rows, (hi.max(0) as usize / band_rows).min(bands - 1))
    };
    let mut starts = vec![0usize; bands + 1];
    for item in items.iter().filter(|i| touches(i)) {
        let (a, b) = span(item);
        for count in &mut starts[a + 1..=b + 1] {
            *count += 1;
        }
    }
    for b in 0..bands {
        starts[b + 1] += starts[b];
    }
    let mut next = starts.clone();
    out.clear();
    out.resize(starts[bands], placeholder);
    for (i, item) in items.iter().enumerate().filter(|(_, i)| touches(i)) {
        let (a, b) = span(item);
        for slot in &mut next[a..=b] {
            out[*slot] = entry(i, item);
            *slot += 1;
        }
    }
    starts
}

/// `x.floor()` as an integer without the call to libm's `floorf` that the baseline
/// x86-64 target (no SSE4.1 rounding instruction) makes; for the screen coordinates of
/// the rasterisers, which they keep within ±1e7.
pub(crate) fn floor(x: f32) -> i64 {
    let i = x as i64;
    i - i64::from((i as f32) > x)
}

/// `x.ceil()` as an integer, as [`floor`].
pub(crate) fn ceil(x: f32) -> i64 {
    let i = x as i64;
    i + i64::from((i as f32) < x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floor_and_ceil_are_the_standard_library_s() {
        for x in [-3.5f32, -3.0, -2.999, -0.5, -0.0, 0.0, 1e-9, 0.5, 1.0, 2.25, 1e6 + 0.5, -1e7, 9.999e6] {
            assert_eq!(floor(x), x.floor() as i64, "{x}");
            assert_eq!(ceil(x), x.ceil() as i64, "{x}");
        }
    }

    #[test]
    fn items_go_to_every_band_they_touch_in_their_order() {
        // The fifth touches no row.
        let items = [(0, 3), (5, 12), (9, 9), (2, 4), (0, -1)];
        let mut out = Vec::new();
        let starts = sort_into_bands(&items, 4, 4, |&r| r, |i, _| i, usize::MAX, &mut out);
        assert_eq!(starts, [0, 2, 4, 6, 7]);
        assert_eq!(out, [0, 3, 1, 3, 1, 2, 1]);
    }
}
