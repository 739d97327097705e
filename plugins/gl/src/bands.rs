//! What the CPU's line rasterisers (`strand_raster.rs`, `wide_lines.rs`) share: sorting
//! items into bands of rows, and floor and ceiling without libm.

use rayon::prelude::*;

/// Items per chunk of [`sort_into_bands`]'s parallel count and scatter: enough that a
/// chunk's per-band counts (a few dozen bands) cost little beside its items.
const ITEMS_PER_CHUNK: usize = 16 << 10;

/// Sorts `items` into bands of `band_rows` rows by a counting sort: `rows` gives the
/// first and last row an item touches (within `0 .. bands · band_rows`), and the item
/// goes, as `entry(index, item)`, into every band those rows touch (none where `first >
/// last`). Within a band the entries keep the items' order (the hair pass blends back to
/// front in it). Returns each band's start in `out` (`bands + 1` of them); `out` is
/// refilled, `placeholder` standing in until each slot is written.
///
/// The items are counted and scattered in chunks on all threads: each chunk's entries in
/// a band go to a slice of that band of their own, after those of the chunks before it,
/// so the result is the same on any number of threads. On one thread this sort was a
/// tenth of the face demo's draw (18 ms of CPU a frame), with the other core idle.
pub(crate) fn sort_into_bands<T: Sync, U: Clone + Send>(
    items: &[T],
    bands: usize,
    band_rows: usize,
    rows: impl Fn(&T) -> (i32, i32) + Sync,
    entry: impl Fn(usize, &T) -> U + Sync,
    placeholder: U,
    out: &mut Vec<U>,
) -> Vec<usize> {
    // The bands an item goes to, as a range (empty where its rows are).
    let span = |item: &T| {
        let (lo, hi) = rows(item);
        if lo > hi {
            return 0..0;
        }
        (lo.max(0) as usize / band_rows).min(bands)..(hi.max(0) as usize / band_rows).min(bands - 1) + 1
    };
    let chunks: Vec<&[T]> = items.chunks(ITEMS_PER_CHUNK).collect();
    // Each chunk's count per band.
    let counts: Vec<Vec<usize>> = chunks
        .par_iter()
        .map(|chunk| {
            let mut count = vec![0usize; bands];
            for item in chunk.iter() {
                for c in &mut count[span(item)] {
                    *c += 1;
                }
            }
            count
        })
        .collect();
    let mut starts = vec![0usize; bands + 1];
    for b in 0..bands {
        starts[b + 1] = starts[b] + counts.iter().map(|c| c[b]).sum::<usize>();
    }
    out.clear();
    out.resize(starts[bands], placeholder);
    scatter_by_chunk(
        out,
        chunks.len(),
        bands,
        |c, b| counts[c][b],
        |c, slices| {
            let first = c * ITEMS_PER_CHUNK;
            let mut next = vec![0usize; bands];
            for (j, item) in chunks[c].iter().enumerate() {
                for b in span(item) {
                    slices[b][next[b]] = entry(first + j, item);
                    next[b] += 1;
                }
            }
        },
    );
    starts
}

/// The stable parallel scatter of [`sort_into_bands`] and of the hair pass's radix sort:
/// `out` is cut bucket by bucket and, within a bucket, chunk by chunk (`count(chunk,
/// bucket)` entries each), and chunk `c`'s slices, one a bucket, go to `fill(c, slices)`
/// on all threads. Each chunk writes only its own slices, after those of the chunks before
/// it in every bucket, so the result is the one a single pass in chunk order gives.
pub(crate) fn scatter_by_chunk<U: Send>(
    out: &mut [U],
    chunks: usize,
    buckets: usize,
    count: impl Fn(usize, usize) -> usize,
    fill: impl Fn(usize, &mut [&mut [U]]) + Sync,
) {
    let mut slices: Vec<Vec<&mut [U]>> = (0..chunks).map(|_| Vec::with_capacity(buckets)).collect();
    let mut rest = out;
    for b in 0..buckets {
        for (c, chunk_slices) in slices.iter_mut().enumerate() {
            let (slice, tail) = std::mem::take(&mut rest).split_at_mut(count(c, b));
            chunk_slices.push(slice);
            rest = tail;
        }
    }
    slices.into_par_iter().enumerate().for_each(|(c, mut s)| fill(c, &mut s));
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

    #[test]
    fn many_chunks_give_what_one_pass_over_the_items_gives() {
        // Items across several chunks, some touching no band, some past the last band's
        // rows, compared with the plain serial counting sort.
        let n = 3 * ITEMS_PER_CHUNK + 123;
        let items: Vec<(i32, i32)> = (0..n as i32)
            .map(|i| {
                let lo = (i * 7919) % 130 - 5;
                (lo, lo + (i % 4) - 1)
            })
            .collect();
        let (bands, band_rows) = (8, 16);
        let mut out = Vec::new();
        let starts = sort_into_bands(&items, bands, band_rows, |&r| r, |i, _| i, usize::MAX, &mut out);
        let mut expected = vec![Vec::new(); bands];
        for (i, &(lo, hi)) in items.iter().enumerate() {
            if lo <= hi {
                let (a, b) = (lo.max(0) as usize / band_rows, (hi.max(0) as usize / band_rows).min(bands - 1));
                for band in expected.iter_mut().take(b + 1).skip(a.min(bands)) {
                    band.push(i);
                }
            }
        }
        let mut at = 0;
        for (b, e) in expected.iter().enumerate() {
            assert_eq!(starts[b], at);
            assert_eq!(&out[starts[b]..starts[b + 1]], e.as_slice(), "band {b}");
            at += e.len();
        }
        assert_eq!(starts[bands], at);
    }
}
