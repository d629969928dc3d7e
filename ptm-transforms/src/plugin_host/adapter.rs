//! Adapts one checked plugin effect into the [`Effect`] contract, so that it is listed,
//! parameterised, parallelised and rendered like a built-in.
#![allow(unsafe_code)]

use std::ffi::c_void;
use std::ops::Range;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use ptm_core::{Basis, Layout, Light, NORMAL_ONE, QuantConvention, ReflectanceMap};
use ptm_plugin_api::abi;

use super::validate::RawEffect;
use crate::{Effect, EffectError, EffectInfo, Frame, Locality, ParamKind, ParamValue, Params, Prepared};

/// Bytes of the buffer a plugin writes its error message into.
const ERROR_CAPACITY: usize = 2048;

/// Where an effect came from, for messages.
#[derive(Debug)]
pub(crate) struct Origin {
    pub(crate) path: PathBuf,
    pub(crate) plugin: String,
}

/// The parts of a plugin effect that its prepared renderers share.
struct Callable {
    origin: Arc<Origin>,
    name: String,
    render: abi::RenderFn,
    instance: *const c_void,
    needs_normals: bool,
    /// Held during each call of an effect that is not thread-safe.
    serial: Option<Mutex<()>>,
}

// SAFETY: `instance` is an opaque pointer into the plugin's static data, which the host never
// frees (libraries stay loaded) and only passes back to the plugin. Concurrent calls happen only
// for effects that declared FLAG_THREAD_SAFE; the others are serialised by `serial`.
unsafe impl Send for Callable {}
// SAFETY: as above.
unsafe impl Sync for Callable {}

/// A plugin effect as the registry sees it.
pub(crate) struct AdaptedEffect {
    info: EffectInfo,
    callable: Arc<Callable>,
}

pub(crate) fn adapt(raw: RawEffect, origin: Arc<Origin>) -> Arc<dyn Effect> {
    let thread_safe = raw.flags & abi::FLAG_THREAD_SAFE != 0;
    let pointwise = raw.flags & abi::FLAG_POINTWISE != 0;
    // A pointwise effect that is not thread-safe gets one call per frame: bands would only
    // queue on the lock.
    let locality = if pointwise && thread_safe { Locality::Pointwise } else { Locality::Neighbourhood };
    let mut description = raw.description;
    if !description.is_empty() {
        description.push(' ');
    }
    description.push_str(&format!("(Plugin '{}', {}.)", origin.plugin, origin.path.display()));
    let info = EffectInfo {
        name: raw.name.clone(),
        label: raw.label,
        description,
        params: raw.params,
        follows_light: raw.flags & abi::FLAG_FOLLOWS_LIGHT != 0,
        locality,
    };
    let callable = Callable {
        origin,
        name: raw.name,
        render: raw.render,
        instance: raw.instance,
        needs_normals: raw.flags & abi::FLAG_NEEDS_NORMALS != 0,
        serial: (!thread_safe).then(|| Mutex::new(())),
    };
    Arc::new(AdaptedEffect { info, callable: Arc::new(callable) })
}

impl Effect for AdaptedEffect {
    fn info(&self) -> &EffectInfo {
        &self.info
    }

    fn prepare(&self, map: &Arc<ReflectanceMap>, params: &Params) -> Result<Box<dyn Prepared>, EffectError> {
        let values = self
            .info
            .params
            .iter()
            .map(|d| encode(&d.kind, params.get(&d.name).unwrap_or(&d.default)))
            .collect::<Vec<f64>>();
        let coefficient_planes: Vec<*const u8> = map.planes().iter().map(|p| p.as_ptr()).collect();
        let rgb_planes: Vec<*const u8> = map.albedo().iter().map(|p| p.as_ptr()).collect();
        let normal_planes: Vec<*const i16> = if self.callable.needs_normals {
            map.normals().planes().iter().map(|p| p.as_ptr()).collect()
        } else {
            Vec::new()
        };
        let quantisation = map.quantisation();
        let mut scale = [0.0; abi::MAX_TERMS];
        let mut bias = [0.0; abi::MAX_TERMS];
        scale[..quantisation.len()].copy_from_slice(&quantisation.scale);
        bias[..quantisation.len()].copy_from_slice(&quantisation.bias);
        let model = abi::ModelView {
            struct_size: size_of::<abi::ModelView>(),
            width: map.width(),
            height: map.height(),
            basis: match map.basis() {
                Basis::Ptm => abi::BASIS_PTM,
                Basis::Hsh { .. } => abi::BASIS_HSH,
            },
            terms: map.basis().term_count() as u32,
            layout: match map.layout() {
                Layout::Lrgb => abi::LAYOUT_LRGB,
                Layout::Rgb => abi::LAYOUT_RGB,
                Layout::Lum => abi::LAYOUT_LUM,
            },
            quantisation: match quantisation.convention {
                QuantConvention::PtmScaleBias => abi::QUANT_PTM,
                QuantConvention::UnitScaleBias => abi::QUANT_UNIT,
            },
            scale,
            bias,
            coefficient_planes: coefficient_planes.as_ptr(),
            coefficient_plane_count: coefficient_planes.len(),
            rgb_planes: if rgb_planes.is_empty() { std::ptr::null() } else { rgb_planes.as_ptr() },
            rgb_plane_count: rgb_planes.len(),
            normal_planes: if normal_planes.is_empty() { std::ptr::null() } else { normal_planes.as_ptr() },
            normal_plane_count: normal_planes.len(),
            normal_one: NORMAL_ONE,
        };
        Ok(Box::new(PreparedPlugin {
            callable: Arc::clone(&self.callable),
            map: Arc::clone(map),
            values,
            model,
            _planes: (coefficient_planes, rgb_planes, normal_planes),
        }))
    }
}

/// A parameter value as the ABI passes it (see `ptm_plugin_api::abi::PARAM_*`).
fn encode(kind: &ParamKind, value: &ParamValue) -> f64 {
    match (kind, value) {
        (_, ParamValue::Float(v)) => f64::from(*v),
        (_, ParamValue::Int(v)) => *v as f64,
        (_, ParamValue::Bool(v)) => f64::from(u8::from(*v)),
        (ParamKind::Choice { options }, ParamValue::Choice(v)) => {
            options.iter().position(|o| o == v).unwrap_or(0) as f64
        }
        (_, ParamValue::Colour([r, g, b])) => f64::from(u32::from(*r) << 16 | u32::from(*g) << 8 | u32::from(*b)),
        // Plugins declare no path parameters; resolved values always match their kind.
        _ => 0.0,
    }
}

/// A plugin effect bound to a map and parameter values.
struct PreparedPlugin {
    callable: Arc<Callable>,
    map: Arc<ReflectanceMap>,
    values: Vec<f64>,
    /// Points into `map` and `_planes`, both owned here and unchanged while this lives.
    model: abi::ModelView,
    _planes: (Vec<*const u8>, Vec<*const u8>, Vec<*const i16>),
}

// SAFETY: the raw pointers in `model` and `_planes` point into the immutable planes of the
// `Arc<ReflectanceMap>` held here and into the pointer vectors held here; nothing writes through
// them, so sharing across threads is sound.
unsafe impl Send for PreparedPlugin {}
// SAFETY: as above.
unsafe impl Sync for PreparedPlugin {}

fn folded(map: &ReflectanceMap, light: Light) -> abi::FoldedWeights {
    let weights = map.quantisation().fold(&map.basis().weights(light));
    let mut out =
        abi::FoldedWeights { constant: weights.constant, terms: weights.factors().len() as u32, ..Default::default() };
    out.factors[..weights.factors().len()].copy_from_slice(weights.factors());
    out
}

/// The host's light-weights service: `context` is the `ReflectanceMap` of the render call.
extern "C" fn host_light_weights(
    context: *const c_void,
    lu: f32,
    lv: f32,
    out: *mut abi::FoldedWeights,
) -> abi::Status {
    if context.is_null() || out.is_null() {
        return abi::STATUS_BAD_REQUEST;
    }
    // SAFETY: the host set `context` to the map of the render call in progress, which the
    // prepared effect keeps alive for the call.
    let map = unsafe { &*(context as *const ReflectanceMap) };
    match catch_unwind(AssertUnwindSafe(|| folded(map, Light::new(lu, lv)))) {
        Ok(weights) => {
            // SAFETY: the plugin passes a pointer to a `FoldedWeights` it owns (ABI rule).
            unsafe { out.write(weights) };
            abi::STATUS_OK
        }
        Err(_) => abi::STATUS_PANICKED,
    }
}

impl Prepared for PreparedPlugin {
    fn render(&self, frame: &Frame, rows: Range<u32>, out: &mut [u8]) -> Result<(), EffectError> {
        let region = frame.region;
        let host = abi::HostServices {
            struct_size: size_of::<abi::HostServices>(),
            context: Arc::as_ptr(&self.map) as *const c_void,
            light_weights: Some(host_light_weights),
        };
        let mut error = [0u8; ERROR_CAPACITY];
        let request = abi::RenderRequest {
            struct_size: size_of::<abi::RenderRequest>(),
            model: &self.model,
            light: frame.light.direction(),
            weights: folded(&self.map, frame.light),
            region: abi::RegionC {
                x: region.x,
                y: region.y,
                width: region.width,
                height: region.height,
                step: region.step,
            },
            first_row: rows.start,
            row_count: rows.end.saturating_sub(rows.start),
            params: if self.values.is_empty() { std::ptr::null() } else { self.values.as_ptr() },
            param_count: self.values.len(),
            out: out.as_mut_ptr(),
            out_len: out.len(),
            error: error.as_mut_ptr(),
            error_capacity: error.len(),
            host: &host,
        };
        let call = self.callable.render;
        let status = {
            // A poisoned lock only means an earlier call panicked in the host; the plugin caught
            // its own panics, so calling it again is fine.
            let _turn = self.callable.serial.as_ref().map(|m| m.lock().unwrap_or_else(|p| p.into_inner()));
            // The call: `request` and everything it points to live on this stack frame or in
            // `self` for its duration; `out` is exclusively borrowed. The plugin follows the ABI
            // (version checked at load) and does not unwind (the export macro catches panics; an
            // escaping panic from a hand-written plugin aborts rather than unwinding, Rust ≥ 1.81).
            call(self.callable.instance, &request)
        };
        if status == abi::STATUS_OK {
            return Ok(());
        }
        let len = error.iter().position(|&b| b == 0).unwrap_or(error.len());
        let message = String::from_utf8_lossy(&error[..len]);
        let message = if message.trim().is_empty() { "no message".into() } else { message };
        let what = match status {
            abi::STATUS_ERROR => format!("{message}"),
            abi::STATUS_PANICKED => format!("the plugin {message}"),
            abi::STATUS_BAD_REQUEST => format!("the plugin refused the render request: {message}"),
            other => format!("the plugin returned the unknown status {other}: {message}"),
        };
        Err(EffectError::Failed {
            effect: self.callable.name.clone(),
            message: format!("{what} [plugin {}]", self.callable.origin.path.display()),
        })
    }
}
