//! Unit-testing a plugin without the host: [`TestModel`] is a small PTM map in memory and
//! [`TestModel::render`] calls an effect through the same C entry point the host uses, so a
//! test exercises the export code as well as the effect.

use std::ffi::c_void;

use crate::PluginEffect;
use crate::abi::{self, FoldedWeights};
use crate::author::{Layout, ParamSpecKind};

/// A PTM-basis map (HP scale and bias convention) for tests.
#[derive(Clone, Debug)]
pub struct TestModel {
    /// Pixels per row.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// The colour layout.
    pub layout: Layout,
    /// Per-term scale: value = (byte − bias) · scale.
    pub scale: [f32; 6],
    /// Per-term bias.
    pub bias: [f32; 6],
    /// `channels × 6` planes of width·height bytes (index channel · 6 + term).
    pub coefficients: Vec<Vec<u8>>,
    /// For LRGB: R, G, B planes.
    pub rgb: Vec<Vec<u8>>,
    /// Normals (Q15: 32767 = 1), or none.
    pub normals: Option<[Vec<i16>; 3]>,
}

impl TestModel {
    /// A LUM map whose brightness is `a3·lu + a4·lv + a5` at every pixel (scale 1, bias 0),
    /// with normals pointing straight up.
    pub fn uniform(width: u32, height: u32, a3: u8, a4: u8, a5: u8) -> Self {
        let n = width as usize * height as usize;
        let mut coefficients = vec![vec![0u8; n]; 6];
        coefficients[3] = vec![a3; n];
        coefficients[4] = vec![a4; n];
        coefficients[5] = vec![a5; n];
        Self {
            width,
            height,
            layout: Layout::Lum,
            scale: [1.0; 6],
            bias: [0.0; 6],
            coefficients,
            rgb: Vec::new(),
            normals: Some([vec![0; n], vec![0; n], vec![32767; n]]),
        }
    }

    /// The folded PTM weights of light (lu, lv).
    pub fn weights(&self, lu: f32, lv: f32) -> FoldedWeights {
        let w = [lu * lu, lv * lv, lu * lv, lu, lv, 1.0];
        let mut out = FoldedWeights { terms: 6, ..Default::default() };
        for (k, w) in w.into_iter().enumerate() {
            out.factors[k] = self.scale[k] * w;
            out.constant -= self.bias[k] * self.scale[k] * w;
        }
        out
    }

    /// Renders the whole map with `effect` under light (lu, lv), the parameters at their
    /// defaults except those named in `params` (values encoded as the ABI passes them; the
    /// host's `ambient` and `height` too, for effects that ask for them).
    pub fn render(
        &self,
        effect: impl PluginEffect,
        lu: f32,
        lv: f32,
        params: &[(&str, f64)],
    ) -> Result<Vec<u8>, String> {
        self.render_at_step(effect, lu, lv, params, 1)
    }

    /// [`TestModel::render`] at reduced resolution: output pixel (i, j) shows map pixel
    /// (i·step, j·step), as the viewer renders a zoomed-out view.
    pub fn render_at_step(
        &self,
        effect: impl PluginEffect,
        lu: f32,
        lv: f32,
        params: &[(&str, f64)],
        step: u32,
    ) -> Result<Vec<u8>, String> {
        self.run(effect, (lu, lv), params, step, false).map(|(rgba, _)| rgba)
    }

    /// (ABI 1.1) Renders a scalar effect ([`crate::EffectSpec::scalar`]) over the whole map:
    /// the values it computes, one per pixel, before the host's colour map.
    pub fn render_scalar(
        &self,
        effect: impl PluginEffect,
        lu: f32,
        lv: f32,
        params: &[(&str, f64)],
    ) -> Result<Vec<f32>, String> {
        self.run(effect, (lu, lv), params, 1, true).map(|(_, values)| values)
    }

    /// Calls `effect` as the host does: prepare, render, release. Path and text parameters get
    /// their defaults; the host's `ambient` and `height` controls (for effects that ask for
    /// them) may be given in `params` by those names.
    fn run(
        &self,
        effect: impl PluginEffect,
        (lu, lv): (f32, f32),
        params: &[(&str, f64)],
        step: u32,
        scalar: bool,
    ) -> Result<(Vec<u8>, Vec<f32>), String> {
        let step = step.max(1);
        let spec = effect.spec();
        let values: Vec<f64> = spec
            .params
            .iter()
            .map(|p| {
                params.iter().find(|(n, _)| *n == p.name).map(|(_, v)| *v).unwrap_or(match &p.kind {
                    ParamSpecKind::Float { default, .. } => f64::from(*default),
                    ParamSpecKind::Int { default, .. } => f64::from(*default),
                    ParamSpecKind::Bool { default } => f64::from(u8::from(*default)),
                    ParamSpecKind::Choice { default, .. } => *default as f64,
                    ParamSpecKind::Colour { default: [r, g, b] } => {
                        f64::from(u32::from(*r) << 16 | u32::from(*g) << 8 | u32::from(*b))
                    }
                    ParamSpecKind::Path { .. } | ParamSpecKind::Text { .. } => 0.0,
                })
            })
            .collect();
        let texts: Vec<std::ffi::CString> = spec
            .params
            .iter()
            .map(|p| match &p.kind {
                ParamSpecKind::Path { default } | ParamSpecKind::Text { default } => {
                    std::ffi::CString::new(default.as_str()).unwrap_or_default()
                }
                _ => std::ffi::CString::default(),
            })
            .collect();
        let texts: Vec<*const std::ffi::c_char> = texts.iter().map(|t| t.as_ptr()).collect();
        let plugin = crate::Plugin::new("test", "0").effect(effect);
        let cell = crate::ExportCell::new();
        let descriptor = cell.descriptor(abi::ABI_VERSION, || plugin);
        // A reference to a descriptor the cell owns, alive until the end of this function.
        let descriptor = descriptor_ref(descriptor).ok_or("the effect could not be exported")?;
        let entry = first_effect(descriptor);
        let planes: Vec<*const u8> = self.coefficients.iter().map(|p| p.as_ptr()).collect();
        let rgb: Vec<*const u8> = self.rgb.iter().map(|p| p.as_ptr()).collect();
        let normals: Vec<*const i16> = self.normals.iter().flatten().map(|p| p.as_ptr()).collect();
        let mut scale = [0.0; abi::MAX_TERMS];
        let mut bias = [0.0; abi::MAX_TERMS];
        scale[..6].copy_from_slice(&self.scale);
        bias[..6].copy_from_slice(&self.bias);
        let model = abi::ModelView {
            struct_size: size_of::<abi::ModelView>(),
            width: self.width,
            height: self.height,
            basis: abi::BASIS_PTM,
            terms: 6,
            layout: match self.layout {
                Layout::Lrgb => abi::LAYOUT_LRGB,
                Layout::Rgb => abi::LAYOUT_RGB,
                Layout::Lum => abi::LAYOUT_LUM,
            },
            quantisation: abi::QUANT_PTM,
            scale,
            bias,
            coefficient_planes: planes.as_ptr(),
            coefficient_plane_count: planes.len(),
            rgb_planes: if rgb.is_empty() { std::ptr::null() } else { rgb.as_ptr() },
            rgb_plane_count: rgb.len(),
            normal_planes: if normals.is_empty() { std::ptr::null() } else { normals.as_ptr() },
            normal_plane_count: normals.len(),
            normal_one: 32767.0,
        };
        let host = abi::HostServices {
            struct_size: size_of::<abi::HostServices>(),
            context: self as *const TestModel as *const c_void,
            light_weights: Some(test_light_weights),
        };
        let lw = (1.0 - lu * lu - lv * lv).max(0.0).sqrt();
        let (columns, rows) = (self.width.div_ceil(step), self.height.div_ceil(step));
        let pixels = columns as usize * rows as usize;
        let mut out = if scalar { Vec::new() } else { vec![0u8; pixels * 4] };
        let mut values_out = if scalar { vec![0.0f32; pixels] } else { Vec::new() };
        let mut error = [0u8; 1024];
        // The host's own controls of effects that ask for them, given in `params` by their
        // names, at the host's defaults otherwise.
        let host_value =
            |name: &str, default: f32| params.iter().find(|(n, _)| *n == name).map_or(default, |(_, v)| *v as f32);
        let ambient = if spec.ambient { host_value("ambient", 0.0) } else { 0.0 };
        let light_height = if spec.point_light { host_value("height", 0.5) } else { 0.0 };
        let point_light = if spec.point_light {
            let (w, h) = (self.width as f32, self.height as f32);
            [w * (1.0 + lu) / 2.0, h * (1.0 + lv) / 2.0, light_height * w.max(h)]
        } else {
            [0.0; 3]
        };
        let mut non_finite = 0usize;
        let request = abi::RenderRequest {
            struct_size: size_of::<abi::RenderRequest>(),
            model: &model,
            light: [lu, lv, lw],
            weights: self.weights(lu, lv),
            region: abi::RegionC { x: 0, y: 0, width: self.width, height: self.height, step },
            first_row: 0,
            row_count: rows,
            params: values.as_ptr(),
            param_count: values.len(),
            out: if scalar { std::ptr::null_mut() } else { out.as_mut_ptr() },
            out_len: out.len(),
            error: error.as_mut_ptr(),
            error_capacity: error.len(),
            host: &host,
            texts: texts.as_ptr(),
            state: std::ptr::null(),
            scalar_out: if scalar { values_out.as_mut_ptr() } else { std::ptr::null_mut() },
            scalar_len: if scalar { values_out.len() } else { 0 },
            ambient,
            point_light,
            light_height,
            non_finite: &mut non_finite,
        };
        let failed = |status, error: &[u8]| {
            let len = error.iter().position(|&b| b == 0).unwrap_or(0);
            format!("status {status}: {}", String::from_utf8_lossy(&error[..len]))
        };
        // The host's order: prepare for these values, render, release.
        let mut state = std::ptr::null();
        if let Some(prepare) = entry.prepare {
            let prepare_request = abi::PrepareRequest {
                struct_size: size_of::<abi::PrepareRequest>(),
                model: &model,
                params: values.as_ptr(),
                param_count: values.len(),
                texts: texts.as_ptr(),
                error: error.as_mut_ptr(),
                error_capacity: error.len(),
            };
            let status = prepare(entry.instance, &prepare_request, &mut state);
            if status != abi::STATUS_OK {
                return Err(failed(status, &error));
            }
        }
        let request = abi::RenderRequest { state, error: error.as_mut_ptr(), ..request };
        let render = entry.render.ok_or("no render function")?;
        let status = render(entry.instance, &request);
        if let (Some(release), false) = (entry.release, state.is_null()) {
            release(entry.instance, state);
        }
        match status {
            abi::STATUS_OK => Ok((out, values_out)),
            status => Err(failed(status, &error)),
        }
    }
}

#[allow(unsafe_code)]
fn descriptor_ref<'a>(ptr: *const abi::PluginDescriptor) -> Option<&'a abi::PluginDescriptor> {
    // SAFETY: the pointer comes from an `ExportCell` that outlives every use in `render`.
    unsafe { ptr.as_ref() }
}

#[allow(unsafe_code)]
fn first_effect(descriptor: &abi::PluginDescriptor) -> &abi::EffectDescriptor {
    // SAFETY: the export always writes at least one valid effect pointer.
    unsafe { &**descriptor.effects }
}

extern "C" fn test_light_weights(context: *const c_void, lu: f32, lv: f32, out: *mut FoldedWeights) -> abi::Status {
    #[allow(unsafe_code)]
    // SAFETY: `context` is the `TestModel` of the render in progress and `out` the plugin's
    // own `FoldedWeights`.
    unsafe {
        let model = &*(context as *const TestModel);
        out.write(model.weights(lu, lv));
    }
    abi::STATUS_OK
}
