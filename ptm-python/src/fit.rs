//! Fitting from Python: `ptm.fit(photos, lights, …)` → `Map` with its quality report, and
//! `ptm.read_lights(path)`.

use std::path::{Path, PathBuf};

use ptm_fit::{Capture, FitOptions, LightFile, Photo, QualityReport, Rounding, Summary, assess, fit as fit_capture};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyString};

use crate::errors::{FitError, OrRaise};
use crate::map::{Map, array, float_rows, readonly};
use crate::names::{parse_basis, parse_layout};

/// Reads a light file (`.lp`: an optional count line, then `image x y z` per photograph).
///
/// Returns (paths, directions): the image paths resolved against the light file's directory, and
/// a float64 array (N, 3) of unit light directions (x right, y up, z towards the camera).
/// Raises `ptm.FitError` naming the file and line of a malformed entry.
#[pyfunction]
pub fn read_lights<'py>(py: Python<'py>, path: PathBuf) -> PyResult<(Vec<String>, Bound<'py, numpy::PyArrayDyn<f64>>)> {
    let file = py.detach(|| LightFile::read(&path)).or_raise()?;
    warn(py, &file.warnings)?;
    let paths = file.entries.iter().map(|e| e.path.display().to_string()).collect();
    let directions = file.entries.iter().flat_map(|e| e.direction).collect();
    Ok((paths, array(py, &[file.entries.len(), 3], directions)?))
}

fn warn(py: Python<'_>, messages: &[String]) -> PyResult<()> {
    if !messages.is_empty() {
        let warnings = py.import("warnings")?;
        for m in messages {
            warnings.call_method1("warn", (m,))?;
        }
    }
    Ok(())
}

/// Decodes image files into photographs under the given lights.
fn decode(paths: &[PathBuf], lights: &[Vec<f64>]) -> Result<Capture, ptm_fit::FitError> {
    let image_error =
        |path: &Path, problem: String| ptm_fit::FitError::Image { file: path.display().to_string(), line: 0, problem };
    let mut photos = Vec::with_capacity(paths.len());
    let mut size = None;
    for (path, l) in paths.iter().zip(lights) {
        let decoded = image::ImageReader::open(path)
            .map_err(|e| image_error(path, format!("cannot open: {e}")))?
            .with_guessed_format()
            .map_err(|e| image_error(path, format!("cannot read: {e}")))?
            .decode()
            .map_err(|e| image_error(path, format!("cannot decode the image: {e}")))?;
        size.get_or_insert((decoded.width(), decoded.height()));
        let light = ptm_core::Light::from_direction(l[0] as f32, l[1] as f32, l[2] as f32);
        photos.push(Photo { name: path.display().to_string(), light, pixels: decoded.into_rgb8().into_raw() });
    }
    let (width, height) = size.unwrap_or((0, 0));
    Capture::new(width, height, photos)
}

/// The capture `photos` and `lights` describe (see `fit`).
fn capture_of(py: Python<'_>, photos: &Bound<'_, PyAny>, lights: Option<&Bound<'_, PyAny>>) -> PyResult<Capture> {
    let directions = |count: usize| -> PyResult<Vec<Vec<f64>>> {
        let lights = lights.ok_or_else(|| PyValueError::new_err("give the lights: an array (N, 3) of directions"))?;
        let rows = float_rows(lights)?;
        if rows.len() != count || rows.iter().any(|r| r.len() != 3) {
            return Err(PyValueError::new_err(format!(
                "lights must be an array ({count}, 3) of directions, one per photograph"
            )));
        }
        Ok(rows)
    };
    if photos.is_instance_of::<PyString>() || photos.hasattr("__fspath__")? {
        let path: PathBuf = photos.extract()?;
        if lights.is_some() {
            return Err(PyValueError::new_err("a light file names the lights: give no lights with it"));
        }
        let capture = py.detach(|| Capture::load(&path, None)).or_raise()?;
        warn(py, capture.warnings())?;
        return Ok(capture);
    }
    if photos.is_instance_of::<PyList>() || photos.is_instance_of::<pyo3::types::PyTuple>() {
        let paths: Vec<PathBuf> = photos.extract()?;
        let lights = directions(paths.len())?;
        return py.detach(|| decode(&paths, &lights)).or_raise();
    }
    let pixels = readonly::<u8>(photos)?;
    use numpy::PyUntypedArrayMethods;
    let [count, height, width, 3] = *pixels.shape() else {
        return Err(PyValueError::new_err(format!(
            "photos must be uint8 (N, height, width, 3), a list of image paths or a light file, not of shape {:?}",
            pixels.shape()
        )));
    };
    let lights = directions(count)?;
    let bytes = pixels.as_slice()?;
    let each = height * width * 3;
    let photos = lights
        .iter()
        .enumerate()
        .map(|(i, l)| Photo {
            name: format!("photo {i}"),
            light: ptm_core::Light::from_direction(l[0] as f32, l[1] as f32, l[2] as f32),
            pixels: bytes[i * each..(i + 1) * each].to_vec(),
        })
        .collect();
    let too_large = || FitError::new_err(format!("{width} × {height} pixels is too large"));
    Capture::new(
        u32::try_from(width).map_err(|_| too_large())?,
        u32::try_from(height).map_err(|_| too_large())?,
        photos,
    )
    .or_raise()
}

fn summary_dict<'py>(py: Python<'py>, summary: Option<Summary>) -> PyResult<Option<Bound<'py, PyDict>>> {
    summary
        .map(|s| {
            let d = PyDict::new(py);
            d.set_item("images", s.images)?;
            d.set_item("rmse", s.rmse)?;
            d.set_item("psnr", s.psnr)?;
            Ok(d)
        })
        .transpose()
}

/// The quality report as a dict.
fn report_dict<'py>(
    py: Python<'py>,
    report: &QualityReport,
    condition: f64,
    warnings: &[String],
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("condition", condition)?;
    d.set_item("warnings", warnings)?;
    let images = PyList::empty(py);
    for q in &report.images {
        let image = PyDict::new(py);
        image.set_item("name", &q.name)?;
        image.set_item("held_out", q.held_out)?;
        image.set_item("rmse", q.rmse)?;
        image.set_item("psnr", q.psnr)?;
        images.append(image)?;
    }
    d.set_item("images", images)?;
    d.set_item("fitted", summary_dict(py, report.fitted)?)?;
    d.set_item("held_out", summary_dict(py, report.held_out)?)?;
    Ok(d)
}

/// Fits a map to photographs taken under known lights, as `ptm fit` does.
///
/// `photos` is a uint8 array (N, height, width, 3) with `lights` a float array (N, 3) of
/// directions (x right, y up, z towards the camera); or a list of N image paths with `lights`;
/// or the path of a light file (`.lp`), which names images and lights itself. `basis` is "ptm",
/// "hsh2", "hsh3" (or "hsh1", "hsh4"); `layout` "LRGB" (a luminance function and per-pixel
/// colour, as HP's fitter) or "RGB". `held_out` lists photographs (indices) left out of the fit
/// to measure how well they are predicted; `rounding` is "lattice" (the renders under the
/// capture's lights move least) or "nearest" (each byte to its nearest). With `report` the map's
/// `fit_report` holds RMSE and PSNR per photograph and per group, the condition number and the
/// warnings. Raises `ptm.FitError` (too few lights, bad light file line, undecodable image).
#[pyfunction]
#[pyo3(signature = (photos, lights = None, *, basis = "ptm", layout = "LRGB", held_out = Vec::new(), rounding = "lattice", report = true))]
#[allow(clippy::too_many_arguments)]
pub fn fit(
    py: Python<'_>,
    photos: &Bound<'_, PyAny>,
    lights: Option<&Bound<'_, PyAny>>,
    basis: &str,
    layout: &str,
    held_out: Vec<usize>,
    rounding: &str,
    report: bool,
) -> PyResult<Map> {
    let rounding = match rounding {
        "lattice" => Rounding::Lattice,
        "nearest" => Rounding::Nearest,
        other => return Err(PyValueError::new_err(format!("rounding is 'lattice' or 'nearest', not '{other}'"))),
    };
    let options =
        FitOptions { basis: parse_basis(basis)?, layout: parse_layout(layout)?, held_out, rounding, rejection: None };
    let capture = capture_of(py, photos, lights)?;
    if let Some(&bad) = options.held_out.iter().find(|&&i| i >= capture.photos().len()) {
        return Err(PyValueError::new_err(format!(
            "held_out index {bad} is past the {} photographs",
            capture.photos().len()
        )));
    }
    let fitted = py.detach(|| fit_capture(&capture, &options, None)).or_raise()?;
    warn(py, &fitted.warnings)?;
    let quality = if report { Some(py.detach(|| assess(&capture, &fitted.map, &options.held_out))) } else { None };
    let mut map = Map::new(fitted.map);
    if let Some(q) = quality {
        map.fit_report = Some(report_dict(py, &q, fitted.condition, &fitted.warnings)?.unbind());
    }
    Ok(map)
}
