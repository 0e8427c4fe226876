//! Loading ONNX Runtime and opening sessions: the library, the built-in
//! model, and the checks of a model's inputs, outputs and class names.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ort::session::{Session, SessionOutputs};
use ort::value::Tensor;

use super::{Letterbox, OnnxError};
use crate::perception::segment::FrameView;

/// The library to load: `ORT_DYLIB_PATH`, else the Python package's.
pub fn find_library() -> Result<PathBuf, OnnxError> {
    if let Some(p) = std::env::var_os("ORT_DYLIB_PATH") {
        let p = PathBuf::from(p);
        return if p.is_file() {
            Ok(p)
        } else {
            Err(OnnxError::Library(format!(
                "ORT_DYLIB_PATH={} is not a file",
                p.display()
            )))
        };
    }
    let out = std::process::Command::new("python3")
        .args([
            "-c",
            "import os, onnxruntime; print(os.path.join(os.path.dirname(onnxruntime.__file__), 'capi'))",
        ])
        .output()
        .map_err(|e| OnnxError::Library(format!("ORT_DYLIB_PATH is not set and python3 cannot be run ({e})")))?;
    if !out.status.success() {
        return Err(OnnxError::Library(
            "ORT_DYLIB_PATH is not set and python3 has no onnxruntime package".into(),
        ));
    }
    let capi = PathBuf::from(String::from_utf8_lossy(&out.stdout).trim());
    let found = std::fs::read_dir(&capi)
        .ok()
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.file_name().and_then(|n| n.to_str()).is_some_and(|n| {
                n.starts_with("libonnxruntime.so")
                    || n.starts_with("libonnxruntime.") && n.ends_with(".dylib")
                    || n == "onnxruntime.dll"
            })
        })
        .filter(|p| !p.to_string_lossy().contains("providers"))
        .min();
    found.ok_or_else(|| OnnxError::Library(format!("no libonnxruntime in {}", capi.display())))
}

/// The process's ONNX Runtime environment, loaded once.
fn environment() -> Result<&'static ort::environment::Environment, OnnxError> {
    static ENV: OnceLock<Result<ort::environment::Environment, OnnxError>> = OnceLock::new();
    ENV.get_or_init(|| {
        let lib = find_library()?;
        let builder = ort::init_from(&lib)
            .map_err(|e| OnnxError::Library(format!("{}: {e}", lib.display())))?;
        builder
            .with_name("proact")
            .build()
            .map_err(|e| OnnxError::Library(format!("{}: {e}", lib.display())))
    })
    .as_ref()
    .map_err(Clone::clone)
}

/// Parses Ultralytics' `names` metadata, a Python dict literal such as
/// `{0: 'person', 1: "traffic light"}`, into names by index.
pub fn parse_names(text: &str) -> Option<Vec<String>> {
    let inner = text.trim().strip_prefix('{')?.strip_suffix('}')?;
    let mut out: Vec<(usize, String)> = Vec::new();
    let mut rest = inner.trim();
    while !rest.is_empty() {
        let colon = rest.find(':')?;
        let idx: usize = rest[..colon].trim().parse().ok()?;
        let after = rest[colon + 1..].trim_start();
        let quote = after.chars().next()?;
        if quote != '\'' && quote != '"' {
            return None;
        }
        let end = after[1..].find(quote)? + 1;
        out.push((idx, after[1..end].to_owned()));
        rest = after[end + 1..].trim_start();
        rest = rest.strip_prefix(',').unwrap_or(rest).trim_start();
    }
    out.sort_by_key(|(i, _)| *i);
    out.iter()
        .enumerate()
        .all(|(k, (i, _))| k == *i)
        .then(|| out.into_iter().map(|(_, n)| n).collect())
}

/// The segmenter ProAct ships (`perception.onnx.model = ""`): trained on
/// `proact dataset` frames by scripts/train_segmenter.py, its training
/// command, data seed and validation scores in `edge/models/proact-seg.json`
/// (docs/perception.md, "A learned segmenter"). Built into the binary, so
/// it needs no file at run time.
pub const BUILTIN_MODEL: &[u8] = include_bytes!("../../../models/proact-seg.onnx");

/// What `perception.onnx.model` names when it is empty.
pub const BUILTIN_NAME: &str = "<built-in proact-seg>";

/// Opens an ONNX Runtime session (one intra-op thread: the estimator
/// shares the edge's cores) on the model file `path`, or on `bytes` named
/// `path` in errors.
pub(crate) fn open_session(path: &Path, bytes: Option<&[u8]>) -> Result<Session, OnnxError> {
    if bytes.is_none() && !path.is_file() {
        return Err(OnnxError::Model {
            path: path.to_path_buf(),
            message: "no such file".into(),
        });
    }
    let env = environment()?;
    let builder = Session::builder(env)
        .and_then(|b| b.with_intra_threads(1).map_err(Into::into))
        .map_err(|e| OnnxError::Model {
            path: path.to_path_buf(),
            message: format!("ONNX Runtime cannot open a session: {e}"),
        })?;
    let mut builder = builder;
    match bytes {
        Some(b) => builder.commit_from_memory(b),
        None => builder.commit_from_file(path),
    }
    .map_err(|e| OnnxError::Model {
        path: path.to_path_buf(),
        message: format!("ONNX Runtime cannot load it: {e}"),
    })
}

/// A session's fixed `[1, 3, H, W]` image input: its name and (H, W).
pub(crate) fn image_input(
    session: &Session,
    bad: &dyn Fn(String) -> OnnxError,
) -> Result<(String, u32, u32), OnnxError> {
    let input = session
        .inputs()
        .first()
        .ok_or_else(|| bad("the model has no input".into()))?;
    let shape = input
        .dtype()
        .tensor_shape()
        .ok_or_else(|| bad("the input is not a tensor".into()))?;
    let dims: Vec<i64> = shape.iter().copied().collect();
    if dims.len() != 4 || dims[1] != 3 || dims[2] <= 0 || dims[3] <= 0 {
        return Err(bad(format!(
            "input {:?} has shape {dims:?}; expected a fixed [1, 3, H, W] (export with a fixed imgsz)",
            input.name()
        )));
    }
    Ok((input.name().to_owned(), dims[3] as u32, dims[2] as u32))
}

/// A second input, which must be an RGB-D model's `depth` `[1, 1, H, W]`
/// at the image input's size: its name, or `None` for an RGB model.
pub(crate) fn depth_input(
    session: &Session,
    in_w: u32,
    in_h: u32,
    bad: &dyn Fn(String) -> OnnxError,
) -> Result<Option<String>, OnnxError> {
    let inputs = session.inputs();
    if inputs.len() > 2 {
        return Err(bad(format!(
            "{} inputs; expected the image and at most a `depth` input",
            inputs.len()
        )));
    }
    let Some(input) = inputs.get(1) else {
        return Ok(None);
    };
    let dims: Vec<i64> = input
        .dtype()
        .tensor_shape()
        .map(|s| s.iter().copied().collect())
        .unwrap_or_default();
    let want = [1, 1, i64::from(in_h), i64::from(in_w)];
    if input.name() != "depth" || dims != want {
        return Err(bad(format!(
            "second input {:?} of shape {dims:?}; expected `depth` of shape {want:?} (metres) or none",
            input.name()
        )));
    }
    Ok(Some(input.name().to_owned()))
}

/// Class names: `classes` where configured, else the model's Ultralytics
/// `names` metadata.
pub(crate) fn class_names(
    session: &Session,
    classes: &[String],
    bad: &dyn Fn(String) -> OnnxError,
) -> Result<Vec<String>, OnnxError> {
    if !classes.is_empty() {
        return Ok(classes.to_vec());
    }
    let meta = session
        .metadata()
        .map_err(|e| bad(format!("no metadata: {e}")))?;
    let names = meta
        .custom("names")
        .ok_or_else(|| bad("no `names` metadata; set perception.onnx.classes".into()))?;
    parse_names(&names).ok_or_else(|| bad(format!("cannot read the `names` metadata {names:?}")))
}

/// A session output's shape as the model states it (-1 where dynamic;
/// empty where unknown).
pub(crate) fn output_shape(session: &Session, i: usize) -> Vec<i64> {
    session
        .outputs()
        .get(i)
        .and_then(|o| {
            o.dtype()
                .tensor_shape()
                .map(|s| s.iter().copied().collect())
        })
        .unwrap_or_default()
}

/// Why an image model could not run on a frame ([`run_image_model`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum RunError {
    /// An RGB-D model's frame has a depth buffer of this many values, not
    /// one per pixel.
    DepthSize(usize),
    /// A tensor could not be built or ONNX Runtime failed: what and why.
    Backend(String),
}

/// Runs an image model (the segmenter, or the prompted path's detector) on
/// a frame letterboxed by `lb` into its `[1, 3, H, W]` input `image`, and,
/// where the model is RGB-D, the frame's depth in metres into its `depth`
/// input `[1, 1, H, W]`.
pub(crate) fn run_image_model<'s>(
    session: &'s mut Session,
    image: &str,
    depth: Option<&str>,
    lb: &Letterbox,
    frame: &FrameView<'_>,
) -> Result<SessionOutputs<'s>, RunError> {
    let (w, h) = (frame.width, frame.height);
    let (iw, ih) = (lb.in_w as usize, lb.in_h as usize);
    let tensor = Tensor::from_array(([1usize, 3, ih, iw], lb.input(frame.rgb, w, h)))
        .map_err(|e| RunError::Backend(format!("input tensor: {e}")))?;
    match depth {
        None => session.run(ort::inputs![image => tensor]),
        Some(name) => {
            if frame.depth.len() != (w * h) as usize {
                return Err(RunError::DepthSize(frame.depth.len()));
            }
            let depth =
                Tensor::from_array(([1usize, 1, ih, iw], lb.depth_input(frame.depth, w, h)))
                    .map_err(|e| RunError::Backend(format!("depth tensor: {e}")))?;
            session.run(ort::inputs![image => tensor, name => depth])
        }
    }
    .map_err(|e| RunError::Backend(format!("ONNX Runtime: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_metadata() {
        assert_eq!(
            parse_names("{0: 'person', 1: \"traffic light\", 2: 'a:b'}"),
            Some(vec!["person".into(), "traffic light".into(), "a:b".into()])
        );
        assert_eq!(parse_names("{}"), Some(vec![]));
        assert_eq!(parse_names("[0, 1]"), None);
        assert_eq!(parse_names("{0: 'a', 2: 'b'}"), None, "gaps");
    }
}
