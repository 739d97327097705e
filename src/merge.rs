//! `grsh merge`: tile files (from `grsh --tile I/N`) back into the images they are part of.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use grsh_engine::tiles::{merge_tiles, output_of_tile, Tile, TILE_EXTENSION};

#[derive(Debug, clap::Args)]
pub struct MergeArgs {
    /// Tile files, or folders to search (recursively) for them.
    #[arg(value_name = "PATH", required = true)]
    paths: Vec<PathBuf>,

    /// Keep the tile files after their image is written.
    #[arg(long)]
    keep: bool,

    /// Print nothing but errors.
    #[arg(short, long)]
    quiet: bool,
}

/// Finds the tile files under `path` (itself, when it is one).
fn collect(path: &Path, out: &mut Vec<PathBuf>) -> Result<(), String> {
    let meta = std::fs::metadata(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    if meta.is_dir() {
        let mut entries: Vec<PathBuf> = std::fs::read_dir(path)
            .map_err(|e| format!("cannot read the folder {}: {e}", path.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .collect();
        entries.sort();
        for e in entries {
            let is_dir = std::fs::symlink_metadata(&e).map(|m| m.is_dir()).unwrap_or(false);
            if is_dir || output_of_tile(&e).is_some() {
                collect(&e, out)?;
            }
        }
    } else if output_of_tile(path).is_some() {
        out.push(path.to_path_buf());
    } else {
        return Err(format!(
            "{} is not a tile file (tile files are named IMAGE.tile-I-of-N.{TILE_EXTENSION})",
            path.display()
        ));
    }
    Ok(())
}

pub fn run(args: &MergeArgs) -> Result<ExitCode, String> {
    let mut files = Vec::new();
    for p in &args.paths {
        collect(p, &mut files)?;
    }
    files.sort();
    files.dedup();
    // Tiles by the image they belong to, which is where their names say.
    let mut images: BTreeMap<PathBuf, Vec<PathBuf>> = BTreeMap::new();
    for f in files {
        if let Some((image, _)) = output_of_tile(&f) {
            images.entry(image).or_default().push(f);
        }
    }
    if images.is_empty() {
        return Err(format!(
            "no tile files (*.{TILE_EXTENSION}) in {}",
            args.paths.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
        ));
    }
    let mut failed = 0usize;
    for (image, tiles) in &images {
        match merge_one(image, tiles, args.keep) {
            Ok(n) => {
                if !args.quiet {
                    eprintln!("grsh: merged {} from {n} tiles", image.display());
                }
            }
            Err(e) => {
                eprintln!("grsh: error: cannot merge {}: {e}", image.display());
                failed += 1;
            }
        }
    }
    if failed > 0 {
        eprintln!("grsh: {failed} of {} images could not be merged", images.len());
        return Ok(ExitCode::from(1));
    }
    Ok(ExitCode::SUCCESS)
}

/// Reads, checks and merges the tiles of `image`, writes it, and removes the tiles.
fn merge_one(image: &Path, files: &[PathBuf], keep: bool) -> Result<usize, String> {
    let mut tiles = Vec::with_capacity(files.len());
    for f in files {
        let tile = Tile::read(f).map_err(|e| e.to_string())?;
        let (_, named) = output_of_tile(f).unwrap_or((PathBuf::new(), tile.tile));
        if named != tile.tile {
            return Err(format!("{} says it is tile {} but is named as tile {named}", f.display(), tile.tile));
        }
        let expected = image.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        if tile.output_name != expected {
            return Err(format!(
                "{} is a tile of {}, not of {expected} (was it renamed?)",
                f.display(),
                tile.output_name
            ));
        }
        tiles.push((f.clone(), tile));
    }
    let (merged, mut options) = merge_tiles(&tiles).map_err(|e| e.to_string())?;
    options.protect = files.to_vec();
    merged.write(image, &options).map_err(|e| e.to_string())?;
    if !keep {
        for f in files {
            std::fs::remove_file(f).map_err(|e| format!("wrote the image, but cannot remove {}: {e}", f.display()))?;
        }
    }
    Ok(files.len())
}
