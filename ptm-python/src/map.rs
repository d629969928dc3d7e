//! `ptm.Map`: a reflectance map read from any supported format or built from numpy arrays,
//! with its data as arrays and rendering with the GIL released.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use numpy::ndarray::{ArrayD, IxDyn};
use numpy::{Element, IntoPyArray, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use ptm_core::ReflectanceMap;
use ptm_io::{Registry, WriteOptions};
use ptm_transforms::{Frame, Region, Renderer};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::PyDict;

use crate::arrays;
use crate::effects::params_from_kwargs;
use crate::errors::{ModelError, OrRaise};
use crate::names::{basis_name, light_tuple, parse_basis, parse_layout, parse_light};
use crate::registry;

/// A numpy array of `shape` that takes over `values` (no copy).
pub fn array<'py, T: Element>(py: Python<'py>, shape: &[usize], values: Vec<T>) -> PyResult<Bound<'py, PyArrayDyn<T>>> {
    let array = ArrayD::from_shape_vec(IxDyn(shape), values)
        .map_err(|e| PyRuntimeError::new_err(format!("internal error: array of shape {shape:?}: {e}")))?;
    Ok(array.into_pyarray(py))
}

/// A C-contiguous numpy array of `T` made from any array-like (converted by numpy, so lists,
/// other dtypes and strided views all work), borrowed for reading.
pub fn readonly<'py, T: Element>(value: &Bound<'py, PyAny>) -> PyResult<PyReadonlyArrayDyn<'py, T>> {
    let dtype = numpy::dtype::<T>(value.py());
    let array = value.py().import("numpy")?.call_method1("ascontiguousarray", (value, dtype))?;
    Ok(array.cast_into::<PyArrayDyn<T>>()?.readonly())
}

/// A relightable image: per-pixel reflectance functions (PTM biquadratic or hemispherical
/// harmonics), kept as the file's quantised bytes with its scale and bias.
///
/// Read one with `ptm.open(path)`, build one with `ptm.from_coefficients(array)` or
/// `ptm.fit(...)`. Its data comes out as numpy arrays (`coefficients()`, `planes()`,
/// `albedo()`, `normals()`), it renders with any effect (`render`, `render_many`) and saves in
/// any format with a writer (`save`).
#[pyclass(module = "ptm", frozen)]
pub struct Map {
    pub(crate) inner: Arc<ReflectanceMap>,
    /// The fit's quality report, for maps made by `ptm.fit`.
    pub(crate) fit_report: Option<Py<PyDict>>,
    /// `planes()`'s array, made on its first call and then shared by every call.
    planes: PyOnceLock<Py<PyArrayDyn<u8>>>,
}

impl Map {
    /// Wraps a map.
    pub fn new(map: ReflectanceMap) -> Self {
        Self::shared(Arc::new(map))
    }

    /// Wraps a map another object holds too (a Python effect's frame).
    pub fn shared(map: Arc<ReflectanceMap>) -> Self {
        Self { inner: map, fit_report: None, planes: PyOnceLock::new() }
    }

    fn full(&self) -> Region {
        Region::full(&self.inner)
    }

    fn region(&self, region: Option<(u32, u32, u32, u32)>, step: u32) -> PyResult<Region> {
        let region = match region {
            Some((x, y, width, height)) => Region { x, y, width, height, step },
            None => Region { step, ..self.full() },
        };
        region.check(&self.inner).or_raise()?;
        Ok(region)
    }

    /// `render`'s work, with the seconds from the effect's look-up to the rendered buffer.
    fn render_timed<'py>(
        &self,
        py: Python<'py>,
        light: Option<&Bound<'py, PyAny>>,
        effect: &str,
        region: Option<(u32, u32, u32, u32)>,
        step: u32,
        params: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<(Bound<'py, PyArrayDyn<u8>>, f64)> {
        let started = Instant::now();
        let renderer = self.renderer(effect, params)?;
        let frame = Frame { light: light_arg(light)?, region: self.region(region, step)? };
        let rgba = py.detach(|| renderer.render(&frame)).or_raise()?;
        let seconds = started.elapsed().as_secs_f64();
        let region = frame.region;
        Ok((array(py, &[region.output_height() as usize, region.output_width() as usize, 4], rgba)?, seconds))
    }

    fn renderer(&self, effect: &str, params: Option<&Bound<'_, PyDict>>) -> PyResult<Renderer> {
        let effect = registry::lookup(effect).or_raise()?;
        let params = params_from_kwargs(effect.info(), params)?;
        Renderer::new(effect, Arc::clone(&self.inner), &params).or_raise()
    }
}

/// Opens a map: the reader is chosen by what the file's header says, as in `ptm info`, never by
/// its name. Takes every format the Rust registry reads: PTM (uncompressed and JPEG), RTI/HSH,
/// and Relight web-format directories.
///
/// Raises `ptm.ReadError` with the file, the line or byte offset and the problem when the file
/// cannot be read; the reader's warnings are issued as Python warnings.
#[pyfunction]
pub fn open(py: Python<'_>, path: PathBuf) -> PyResult<Map> {
    let loaded = py.detach(|| Registry::with_builtins().open(&path)).or_raise()?;
    if !loaded.warnings.is_empty() {
        let warnings = py.import("warnings")?;
        for w in &loaded.warnings {
            warnings.call_method1("warn", (format!("{}: {w}", path.display()),))?;
        }
    }
    Ok(Map::new(loaded.map))
}

/// Builds a map from float coefficients: an array (height, width, channels, terms) on the
/// 0..255 intensity scale, as `Map.coefficients()` returns.
///
/// `basis` is "ptm" (6 terms) or "hsh1" to "hsh4" (1, 4, 9, 16 terms). `layout` is "RGB"
/// (3 channels), "LRGB" (1 channel plus `albedo`, an (height, width, 3) uint8 array) or "LUM"
/// (1 channel); by default it follows from the channels and whether `albedo` is given. Per
/// term, the scale and bias that cover the values of every channel are chosen as the fitter
/// chooses them, and each value becomes its nearest byte, so `coefficients()` of the result is
/// within half a quantisation step of the input. Raises `ptm.ModelError` for arrays that do not
/// make a map (wrong shape, non-finite values).
#[pyfunction]
#[pyo3(signature = (coefficients, basis = "ptm", layout = None, albedo = None))]
pub fn from_coefficients(
    py: Python<'_>,
    coefficients: &Bound<'_, PyAny>,
    basis: &str,
    layout: Option<&str>,
    albedo: Option<&Bound<'_, PyAny>>,
) -> PyResult<Map> {
    let basis = parse_basis(basis)?;
    let values = readonly::<f32>(coefficients)?;
    let shape = values.shape().to_vec();
    let [height, width, channels, terms] = shape[..] else {
        return Err(ModelError::new_err(format!(
            "coefficients must be an array (height, width, channels, terms), not of shape {shape:?}"
        )));
    };
    if terms != basis.term_count() {
        return Err(ModelError::new_err(format!(
            "the {} basis has {} terms, but the coefficients have {terms}",
            basis_name(basis),
            basis.term_count()
        )));
    }
    let layout = match layout {
        Some(name) => parse_layout(name)?,
        None if channels == 3 => ptm_core::Layout::Rgb,
        None if albedo.is_some() => ptm_core::Layout::Lrgb,
        None => ptm_core::Layout::Lum,
    };
    if channels != layout.coefficient_channels() {
        return Err(ModelError::new_err(format!(
            "a {} map has {} coefficient channel(s), but the array has {channels}",
            layout.name(),
            layout.coefficient_channels()
        )));
    }
    let (width, height) = match (u32::try_from(width), u32::try_from(height)) {
        (Ok(w), Ok(h)) => (w, h),
        _ => return Err(ModelError::new_err(format!("{width} × {height} pixels is too large"))),
    };
    let albedo = albedo.map(readonly::<u8>).transpose()?;
    if let Some(a) = &albedo
        && a.shape() != [height as usize, width as usize, 3]
    {
        return Err(ModelError::new_err(format!(
            "albedo must be an array ({height}, {width}, 3) of uint8, not of shape {:?}",
            a.shape()
        )));
    }
    let values = values.as_slice()?;
    let albedo = albedo.as_ref().map(|a| a.as_slice()).transpose()?;
    let map =
        py.detach(|| arrays::quantise(width, height, basis, layout, values, albedo)).map_err(ModelError::new_err)?;
    Ok(Map::new(map))
}

#[pymethods]
impl Map {
    /// Pixels per row.
    #[getter]
    fn width(&self) -> u32 {
        self.inner.width()
    }

    /// Rows.
    #[getter]
    fn height(&self) -> u32 {
        self.inner.height()
    }

    /// The basis: "ptm", or "hsh1" to "hsh4".
    #[getter]
    fn basis(&self) -> String {
        basis_name(self.inner.basis())
    }

    /// The colour layout: "LRGB", "RGB" or "LUM".
    #[getter]
    fn layout(&self) -> &'static str {
        self.inner.layout().name()
    }

    /// Coefficients per colour channel (6 for PTM, order² for HSH).
    #[getter]
    fn terms(&self) -> usize {
        self.inner.basis().term_count()
    }

    /// Coefficient channels: 3 for RGB, 1 for LRGB and LUM.
    #[getter]
    fn channels(&self) -> usize {
        self.inner.layout().coefficient_channels()
    }

    /// The per-term scale of the first colour channel, as the file stores it (see
    /// `quantisation` for maps whose channels have their own).
    #[getter]
    fn scale(&self) -> Vec<f64> {
        shortest(self.inner.quantisation().scale(0))
    }

    /// The per-term bias of the first colour channel, as the file stores it.
    #[getter]
    fn bias(&self) -> Vec<f64> {
        shortest(self.inner.quantisation().bias(0))
    }

    /// How bytes become values: "ptm" for value = (byte − bias)·scale (HP PTM), "unit" for
    /// value = (byte/255·scale + bias)·255 (RTI, HSH).
    #[getter]
    fn quantisation(&self) -> &'static str {
        match self.inner.quantisation().convention {
            ptm_core::QuantConvention::PtmScaleBias => "ptm",
            ptm_core::QuantConvention::UnitScaleBias => "unit",
        }
    }

    /// The format it was read from (e.g. "PTM_FORMAT_LRGB"; "numpy" for built maps).
    #[getter]
    fn format(&self) -> String {
        self.inner.source().format.clone()
    }

    /// The fit's quality report for maps made by `ptm.fit` (None otherwise): a dict with
    /// `condition`, `warnings`, `images` (per photograph: name, held_out, rmse, psnr), `fitted`
    /// and `held_out` (images, rmse, psnr, or None).
    #[getter]
    fn fit_report(&self, py: Python<'_>) -> Option<Py<PyDict>> {
        self.fit_report.as_ref().map(|r| r.clone_ref(py))
    }

    /// The coefficient values on the 0..255 intensity scale (scale and bias applied), float32
    /// of shape (height, width, channels, terms). A new array each call.
    fn coefficients<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
        let (map, region) = (Arc::clone(&self.inner), self.full());
        let values = py.detach(|| arrays::coefficient_values(&map, &region));
        array(py, &[map.height() as usize, map.width() as usize, self.channels(), self.terms()], values)
    }

    /// The quantised bytes as stored, uint8 of shape (channels · terms, height, width): plane
    /// `c · terms + k` is term k of channel c (a map whose channels share their planes, as
    /// Relight's PCA maps do, shows the shared planes once per channel).
    ///
    /// Read-only, and no copy after the first call: the first call copies the planes once (one
    /// memcpy a plane, as the map keeps each plane in its own allocation and a view straight
    /// over them would need unsafe code, which this project keeps to the plugin boundary) into
    /// an array the Map keeps; every call returns a view of that array, so two calls share
    /// memory and a view keeps the data alive after the Map is gone. Writing raises ValueError
    /// (`np.array(m.planes())` gives a writable copy). The kept array costs the planes' bytes
    /// once more while the Map lives.
    fn planes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<u8>>> {
        let kept = self.planes.get_or_try_init(py, || -> PyResult<_> {
            let map = Arc::clone(&self.inner);
            let bytes = py.detach(|| arrays::plane_bytes(&map));
            let kept = array(py, &[self.channels() * self.terms(), map.height() as usize, map.width() as usize], bytes)?;
            kept.call_method1("setflags", (false,))?;
            Ok(kept.unbind())
        })?;
        // A view, not the kept array itself: its base is the read-only kept array, so numpy
        // refuses to make it writable again.
        Ok(kept.bind(py).call_method0("view")?.cast_into::<PyArrayDyn<u8>>()?)
    }

    /// The per-pixel colour of an LRGB map, uint8 of shape (height, width, 3); None for RGB and
    /// LUM maps.
    fn albedo<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArrayDyn<u8>>>> {
        let (map, region) = (Arc::clone(&self.inner), self.full());
        let bytes = py.detach(|| arrays::albedo_bytes(&map, &region));
        bytes.map(|b| array(py, &[map.height() as usize, map.width() as usize, 3], b)).transpose()
    }

    /// The surface normals, float32 of shape (height, width, 3): x right, y up, z towards the
    /// viewer, unit length. Computed on first use (all cores) and kept.
    fn normals<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
        let (map, region) = (Arc::clone(&self.inner), self.full());
        let values = py.detach(|| arrays::normal_values(&map, &region));
        array(py, &[map.height() as usize, map.width() as usize, 3], values)
    }

    /// Writes the map in `format` (a writer name: "LRGB", "RGB", "JPEG_LRGB", "JPEG_RGB",
    /// "rti", "hsh", "relight"); `jpeg_quality` (1–100) applies to the JPEG formats. Raises
    /// `ptm.WriteError` naming the file and why.
    #[pyo3(signature = (path, format = "LRGB", jpeg_quality = 90))]
    fn save(&self, py: Python<'_>, path: PathBuf, format: &str, jpeg_quality: u8) -> PyResult<()> {
        if !(1..=100).contains(&jpeg_quality) {
            return Err(PyValueError::new_err(format!("jpeg_quality must be 1 to 100, not {jpeg_quality}")));
        }
        let options = WriteOptions { jpeg_quality, ..WriteOptions::default() };
        let map = Arc::clone(&self.inner);
        py.detach(|| Registry::with_builtins().save(&map, &path, format, &options)).or_raise()
    }

    /// Relights the map: an RGBA image, uint8 of shape (rows, columns, 4).
    ///
    /// `light` is (lu, lv) on the texture plane (lu right, lv up, inside the unit circle) or a
    /// direction (x, y, z). `effect` is any name of `ptm.effects()`; its parameters are keyword
    /// arguments (`m.render((0.3, 0.5), "specular", exponent=40)`), checked against their
    /// ranges. `region` (x, y, width, height) renders part of the map, `step` every step-th
    /// pixel. The GIL is released while rendering, which uses every core as `ptm render` does;
    /// the pixels are the same as those of `ptm render`.
    #[pyo3(signature = (light = None, effect = "directional", region = None, step = 1, **params))]
    fn render<'py>(
        &self,
        py: Python<'py>,
        light: Option<&Bound<'py, PyAny>>,
        effect: &str,
        region: Option<(u32, u32, u32, u32)>,
        step: u32,
        params: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<Bound<'py, PyArrayDyn<u8>>> {
        Ok(self.render_timed(py, light, effect, region, step, params)?.0)
    }

    /// Renders one frame per light, uint8 of shape (lights, rows, columns, 4): the effect is
    /// prepared once (for a light sweep or a video). Arguments as for `render`; `lights` is a
    /// sequence or an (N, 2) or (N, 3) array.
    #[pyo3(signature = (lights, effect = "directional", region = None, step = 1, **params))]
    fn render_many<'py>(
        &self,
        py: Python<'py>,
        lights: &Bound<'py, PyAny>,
        effect: &str,
        region: Option<(u32, u32, u32, u32)>,
        step: u32,
        params: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<Bound<'py, PyArrayDyn<u8>>> {
        let renderer = self.renderer(effect, params)?;
        let region = self.region(region, step)?;
        let lights = float_rows(lights)?.iter().map(|l| parse_light(l)).collect::<PyResult<Vec<_>>>()?;
        let len = region.output_len();
        let mut out = vec![0u8; len * lights.len()];
        py.detach(|| {
            out.chunks_mut(len.max(1))
                .zip(&lights)
                .try_for_each(|(chunk, &light)| renderer.render_into(&Frame { light, region }, chunk))
        })
        .or_raise()?;
        let shape = [lights.len(), region.output_height() as usize, region.output_width() as usize, 4];
        array(py, &shape, out)
    }

    /// `render`, also returning the seconds spent in Rust: the effect looked up and prepared
    /// and the frame rendered (GIL released), without the call from Python, the conversion of
    /// the arguments and the numpy array. For `benches/render_overhead.py`, which times the
    /// call around it; not part of the API.
    #[pyo3(signature = (light = None, effect = "directional", region = None, step = 1, **params))]
    fn _render_timed<'py>(
        &self,
        py: Python<'py>,
        light: Option<&Bound<'py, PyAny>>,
        effect: &str,
        region: Option<(u32, u32, u32, u32)>,
        step: u32,
        params: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<(Bound<'py, PyArrayDyn<u8>>, f64)> {
        self.render_timed(py, light, effect, region, step, params)
    }

    /// The relit colour of pixel (x, y) by the reference formula, unclamped (r, g, b) on the
    /// 0..255 scale: what every renderer must agree with.
    fn evaluate(&self, x: u32, y: u32, light: &Bound<'_, PyAny>) -> PyResult<(f32, f32, f32)> {
        if x >= self.inner.width() || y >= self.inner.height() {
            return Err(PyValueError::new_err(format!(
                "pixel ({x}, {y}) is outside the {}×{} map",
                self.inner.width(),
                self.inner.height()
            )));
        }
        let [r, g, b] = self.inner.evaluate(x, y, light_arg(Some(light))?);
        Ok((r, g, b))
    }

    fn __repr__(&self) -> String {
        format!(
            "<ptm.Map {}×{} {} {} from {}>",
            self.inner.width(),
            self.inner.height(),
            self.basis(),
            self.layout(),
            if self.inner.source().format.is_empty() { "memory" } else { &self.inner.source().format }
        )
    }
}

/// f32 values as the f64 with the same shortest decimal form (0.563815, not 0.5638149976730347),
/// so that Python shows the numbers the file holds.
fn shortest(values: &[f32]) -> Vec<f64> {
    values.iter().map(|v| v.to_string().parse().unwrap_or(f64::from(*v))).collect()
}

/// The rows of a float array-like: (N, k) → N vectors of k numbers; a flat sequence is one row.
pub fn float_rows(value: &Bound<'_, PyAny>) -> PyResult<Vec<Vec<f64>>> {
    let array = readonly::<f64>(value)?;
    let values = array.as_slice()?;
    match *array.shape() {
        [k] => Ok(vec![values[..k].to_vec()]),
        [_, k] if k > 0 => Ok(values.chunks(k).map(<[f64]>::to_vec).collect()),
        [_, _] => Ok(Vec::new()),
        ref shape => Err(PyValueError::new_err(format!("expected lights as (N, 2) or (N, 3), not of shape {shape:?}"))),
    }
}

/// One light from Python: (lu, lv), (x, y, z), or None for overhead.
pub fn light_arg(value: Option<&Bound<'_, PyAny>>) -> PyResult<ptm_core::Light> {
    match value {
        None => Ok(ptm_core::Light::OVERHEAD),
        Some(v) => match float_rows(v)?.as_slice() {
            [one] => parse_light(one),
            _ => Err(PyValueError::new_err("a light is (lu, lv) or (x, y, z)")),
        },
    }
}

/// (lu, lv, lw) of a light given as (lu, lv) or (x, y, z), as the renderers use it.
#[pyfunction]
pub fn light(light: &Bound<'_, PyAny>) -> PyResult<(f32, f32, f32)> {
    Ok(light_tuple(light_arg(Some(light))?))
}
