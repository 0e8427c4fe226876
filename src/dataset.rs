//! `proact dataset --out DIR --frames N [--seed S]`: rendered, labelled
//! tabletop frames for training a segmenter (docs/perception.md, "A learned
//! segmenter"). The layout is Ultralytics' YOLO-seg dataset layout, so
//! `yolo train data=DIR/data.yaml` reads it as it is, plus the exact masks
//! and depth:
//!
//! ```text
//! DIR/data.yaml                 path, train, val, names
//! DIR/images/{train,val}/K.png  RGB, the camera's resolution
//! DIR/labels/{train,val}/K.txt  one line an object: class x1 y1 x2 y2 …
//!                               (the outline, normalised to 0..1)
//! DIR/masks/{train,val}/K.png   8-bit: pixel = the object's line + 1,
//!                               0 none, 255 an object too small to label
//! DIR/depth/{train,val}/K.png   16-bit millimetres, 0 where none
//! DIR/frames.jsonl              per frame: split, scene, camera, objects
//! DIR/grid.png                  the first 16 frames, outlines drawn
//! ```
//!
//! Frame K of seed S is the same on every run; every `--val-every`-th frame
//! goes to `val`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context as _;
use proact_sim::dataset::{self, Sample};
use proact_sim::render::Instance;

use crate::config::ProactConfig;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Folder to write the dataset into (created if needed).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// How many frames to render.
    #[arg(long, value_name = "N")]
    frames: u32,
    /// Seed: frame K of seed S is the same on every run.
    #[arg(long, default_value_t = 1, value_name = "S")]
    seed: u64,
    /// Every this many frames, one goes to the validation split (frames
    /// K with K % M == M - 1); 0: no validation split.
    #[arg(long, default_value_t = 10, value_name = "M")]
    val_every: u32,
    /// The first frame's index (to extend a dataset, or to render frames
    /// held back from training: another seed is the cleaner way).
    #[arg(long, default_value_t = 0, value_name = "K")]
    first: u32,
    /// Paint the containers in any colour (the scenario's red and white 40 %,
    /// light greys and whites 30 %, anything 30 %) instead of red and
    /// white. Not how the shipped model's data was drawn (docs/perception.md).
    #[arg(long)]
    paint_containers: bool,
    /// Fill the containers as mid-sorting: up to three more objects of any
    /// kind in each, where they fit (the built-in model's data,
    /// docs/perception.md).
    #[arg(long)]
    fill_containers: bool,
}

pub fn command(_config: &ProactConfig, args: Args) -> ExitCode {
    if args.frames == 0 {
        return crate::fail(crate::BAD_INPUT, &"--frames 0: nothing to write (N ≥ 1)");
    }
    match write(&args) {
        Ok(summary) => {
            println!("{summary}");
            ExitCode::SUCCESS
        }
        Err(e) => crate::fail(1, &format!("{e:#}")),
    }
}

fn split(args: &Args, k: u32) -> &'static str {
    if args.val_every > 0 && k % args.val_every == args.val_every - 1 {
        "val"
    } else {
        "train"
    }
}

fn write(args: &Args) -> anyhow::Result<String> {
    let out = &args.out;
    for kind in ["images", "labels", "masks", "depth"] {
        for s in ["train", "val"] {
            let d = out.join(kind).join(s);
            std::fs::create_dir_all(&d)
                .with_context(|| format!("cannot create {}", d.display()))?;
        }
    }
    let classes = dataset::classes();
    let mut yaml = String::from(
        "# Written by `proact dataset`: rendered ProAct tabletop frames.\n\
         path: .\ntrain: images/train\nval: images/val\n",
    );
    let _ = writeln!(yaml, "nc: {}", classes.len());
    yaml.push_str("names:\n");
    for (i, c) in classes.iter().enumerate() {
        let _ = writeln!(yaml, "  {i}: {c}");
    }
    let _ = writeln!(
        yaml,
        "# seed {}, frames {}..{}, every {}th to val{}{}",
        args.seed,
        args.first,
        args.first + args.frames,
        args.val_every,
        if args.paint_containers {
            ", containers painted"
        } else {
            ""
        },
        if args.fill_containers {
            ", containers filled"
        } else {
            ""
        }
    );
    std::fs::write(out.join("data.yaml"), yaml).context("cannot write data.yaml")?;

    // Frames render on every core; each worker takes every n-th index.
    let workers = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
        .min(args.frames as usize);
    let indices: Vec<u32> = (args.first..args.first + args.frames).collect();
    let results: Vec<anyhow::Result<Vec<(u32, String, usize)>>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..workers)
            .map(|w| {
                let mine: Vec<u32> = indices.iter().copied().skip(w).step_by(workers).collect();
                s.spawn(move || -> anyhow::Result<Vec<(u32, String, usize)>> {
                    let mut lines = Vec::new();
                    for k in mine {
                        let sample = dataset::sample_with(args.seed, k, options(args))
                            .map_err(|e| anyhow::anyhow!("frame {k}: {e}"))?;
                        let n = sample.objects.len();
                        let line = save(out, split(args, k), k, &sample)?;
                        lines.push((k, line, n));
                    }
                    Ok(lines)
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err(anyhow::anyhow!("a render worker panicked")))
            })
            .collect()
    });
    let mut lines = Vec::new();
    for r in results {
        lines.extend(r?);
    }
    lines.sort_by_key(|(k, _, _)| *k);
    let objects: usize = lines.iter().map(|(_, _, n)| n).sum();
    let manifest: String = lines.iter().map(|(_, l, _)| format!("{l}\n")).collect();
    std::fs::write(out.join("frames.jsonl"), manifest).context("cannot write frames.jsonl")?;
    let grid_frames: Vec<u32> = indices.iter().copied().take(16).collect();
    grid(out, args, &grid_frames)?;
    let val = indices.iter().filter(|k| split(args, **k) == "val").count();
    Ok(format!(
        "proact dataset: {} frames in {} ({} train, {val} val; seed {}; {objects} labelled objects, {} classes); data.yaml, frames.jsonl, grid.png",
        args.frames,
        out.display(),
        args.frames as usize - val,
        args.seed,
        classes.len()
    ))
}

/// Writes frame `k`'s files; returns its manifest line.
fn save(out: &Path, split: &str, k: u32, s: &Sample) -> anyhow::Result<String> {
    let f = &s.frame;
    let (w, h) = (f.width, f.height);
    let name = format!("{k:06}");
    let path = |kind: &str, ext: &str| out.join(kind).join(split).join(format!("{name}.{ext}"));
    let img = image::RgbImage::from_raw(w, h, f.rgb.clone()).context("image of the wrong size")?;
    let p = path("images", "png");
    img.save(&p)
        .with_context(|| format!("cannot write {}", p.display()))?;
    let mut labels = String::new();
    for o in &s.objects {
        let _ = write!(labels, "{}", o.class);
        for [u, v] in &o.polygon {
            let _ = write!(
                labels,
                " {:.5} {:.5}",
                (f64::from(*u) + 0.5) / f64::from(w),
                (f64::from(*v) + 0.5) / f64::from(h)
            );
        }
        labels.push('\n');
    }
    let p = path("labels", "txt");
    std::fs::write(&p, labels).with_context(|| format!("cannot write {}", p.display()))?;
    // Too small to label: 255, so that training can leave those pixels out.
    let mut mask: Vec<u8> = f
        .instance
        .iter()
        .map(|&v| u8::from(matches!(Instance::decode(v), Instance::Object(_))) * 255)
        .collect();
    for (i, o) in s.objects.iter().enumerate() {
        let id = u8::try_from(i + 1).unwrap_or(254).min(254);
        for &p in &o.pixels {
            mask[p as usize] = id;
        }
    }
    let p = path("masks", "png");
    image::GrayImage::from_raw(w, h, mask)
        .context("mask of the wrong size")?
        .save(&p)
        .with_context(|| format!("cannot write {}", p.display()))?;
    save_depth_mm(&path("depth", "png"), w, h, &f.depth)?;
    let c = &s.camera;
    let t = c.base_from_camera.translation.vector;
    let r = c.base_from_camera.rotation.coords;
    let line = serde_json::json!({
        "frame": k,
        "split": split,
        "file": format!("{name}.png"),
        "scene": s.scene,
        "width": w,
        "height": h,
        "camera": {
            "fx": c.fx, "fy": c.fy, "cx": c.cx, "cy": c.cy,
            "base_from_camera": {"translation": [t.x, t.y, t.z], "quaternion_xyzw": [r.x, r.y, r.z, r.w]},
        },
        "objects": s.objects.iter().map(|o| serde_json::json!({
            "class": o.class,
            "label": o.label,
            "pixels": o.pixels.len(),
            "bbox": o.bbox,
        })).collect::<Vec<_>>(),
    });
    Ok(line.to_string())
}

/// Class colours for the grid's outlines.
const PALETTE: [[u8; 3]; 8] = [
    [255, 64, 64],
    [64, 255, 64],
    [64, 160, 255],
    [255, 200, 0],
    [255, 0, 255],
    [0, 255, 255],
    [255, 128, 0],
    [255, 255, 255],
];

/// The first frames, at half size, 4 to a row, every labelled outline drawn
/// in its class's colour.
/// How the frames are drawn beyond their seed and index.
fn options(args: &Args) -> dataset::Options {
    dataset::Options {
        paint_containers: args.paint_containers,
        fill_containers: args.fill_containers,
    }
}

fn grid(out: &Path, args: &Args, frames: &[u32]) -> anyhow::Result<()> {
    let (cols, tw, th) = (4u32, 320u32, 240u32);
    let rows = (frames.len() as u32).div_ceil(cols).max(1);
    let mut canvas = image::RgbImage::new(cols * tw, rows * th);
    for (i, &k) in frames.iter().enumerate() {
        let s = dataset::sample_with(args.seed, k, options(args))
            .map_err(|e| anyhow::anyhow!("frame {k}: {e}"))?;
        let f = &s.frame;
        let (ox, oy) = ((i as u32 % cols) * tw, (i as u32 / cols) * th);
        let (sx, sy) = (
            f.width as f64 / f64::from(tw),
            f.height as f64 / f64::from(th),
        );
        for y in 0..th {
            for x in 0..tw {
                let (u, v) = ((f64::from(x) * sx) as u32, (f64::from(y) * sy) as u32);
                let at = ((v * f.width + u) * 3) as usize;
                if let Some(px) = f.rgb.get(at..at + 3) {
                    canvas.put_pixel(ox + x, oy + y, image::Rgb([px[0], px[1], px[2]]));
                }
            }
        }
        for o in &s.objects {
            let colour = image::Rgb(PALETTE[o.class % PALETTE.len()]);
            let n = o.polygon.len();
            for j in 0..n {
                let (a, b) = (o.polygon[j], o.polygon[(j + 1) % n]);
                let steps = (a[0].abs_diff(b[0]).max(a[1].abs_diff(b[1])) as usize).max(1);
                for t in 0..=steps {
                    let f = t as f64 / steps as f64;
                    let u = f64::from(a[0]) + (f64::from(b[0]) - f64::from(a[0])) * f;
                    let v = f64::from(a[1]) + (f64::from(b[1]) - f64::from(a[1])) * f;
                    let (x, y) = ((u / sx) as u32, (v / sy) as u32);
                    if x < tw && y < th {
                        canvas.put_pixel(ox + x, oy + y, colour);
                    }
                }
            }
        }
    }
    let p = out.join("grid.png");
    canvas
        .save(&p)
        .with_context(|| format!("cannot write {}", p.display()))
}

/// Depth in metres (0: nothing measured) as a 16-bit grey PNG in mm, the
/// dataset's `depth/` format (also `proact render`'s `depth_mm.png`).
pub fn save_depth_mm(p: &Path, w: u32, h: u32, depth: &[f32]) -> anyhow::Result<()> {
    let mm: Vec<u16> = depth
        .iter()
        .map(|&d| (f64::from(d) * 1e3).round().clamp(0.0, 65535.0) as u16)
        .collect();
    image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(w, h, mm)
        .context("depth of the wrong size")?
        .save(p)
        .with_context(|| format!("cannot write {}", p.display()))
}
