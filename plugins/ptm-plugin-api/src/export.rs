//! The plugin side of the boundary: turns [`PluginEffect`]s into the static C descriptors and
//! implements the one render trampoline that every exported effect uses. The crate's `unsafe`
//! code is here (reading the host's request), in `simd` (the call into the AVX2-compiled copy
//! of a pixel loop, after the feature check) and in `testing` (the test harness that plays
//! the host); the author's own code has none, and the two symbols [`crate::export_plugin!`]
//! generates only mark themselves `no_mangle`.
#![allow(unsafe_code)]

use std::ffi::{CString, c_char, c_void};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::OnceLock;

use crate::abi::{self, EffectDescriptor, ParamDescriptor, PluginDescriptor, RenderRequest, Status};
use crate::author::{
    Basis, EffectSpec, FoldedWeights, Layout, MAX_PLANES, ModelData, Output, ParamSpecKind, PluginEffect, PrepareInput,
    Quantisation, Region, RenderInput, State,
};

/// The effects a library exports, collected by [`crate::export_plugin!`].
pub struct Plugin {
    name: String,
    version: String,
    effects: Vec<Box<dyn PluginEffect>>,
}

impl Plugin {
    /// A plugin with a name and version (shown in the host's messages) and no effects yet.
    pub fn new(name: &str, version: &str) -> Self {
        Self { name: name.to_owned(), version: version.to_owned(), effects: Vec::new() }
    }

    /// Adds an effect.
    pub fn effect(mut self, effect: impl PluginEffect) -> Self {
        self.effects.push(Box::new(effect));
        self
    }
}

/// What one effect's descriptor points at: the effect and its spec, at a stable address.
struct EffectSlot {
    effect: Box<dyn PluginEffect>,
    spec: EffectSpec,
}

/// The descriptors and everything they point into, built once and kept for the process life.
// Boxes, not plain vectors: the descriptors point at each element, and the vectors grow while
// they are built, which would move unboxed elements.
#[allow(clippy::vec_box)]
struct Exported {
    descriptor: PluginDescriptor,
    // The fields below are never read by name: they own the memory the descriptor points at.
    _strings: Vec<CString>,
    _option_lists: Vec<Vec<*const c_char>>,
    _params: Vec<Box<ParamDescriptor>>,
    _param_lists: Vec<Vec<*const ParamDescriptor>>,
    _effects: Vec<Box<EffectDescriptor>>,
    _effect_list: Vec<*const EffectDescriptor>,
    _slots: Vec<Box<EffectSlot>>,
}

// SAFETY: the raw pointers in `Exported` point only into heap memory that `Exported` itself
// owns (CStrings, boxes, vectors that are never changed after construction), and that memory is
// only ever read, so sharing it across threads is sound. The effects are `Send + Sync`.
unsafe impl Send for Exported {}
// SAFETY: as above: immutable after construction.
unsafe impl Sync for Exported {}

/// The once-built export of a library; [`crate::export_plugin!`] keeps one in a static.
pub struct ExportCell(OnceLock<Option<Exported>>);

impl Default for ExportCell {
    fn default() -> Self {
        Self::new()
    }
}

impl ExportCell {
    /// An empty cell.
    pub const fn new() -> Self {
        Self(OnceLock::new())
    }

    /// The library's descriptor, built by `build` on first use; null if the host's ABI major
    /// differs, or if the descriptors cannot be built (the reason goes to stderr).
    pub fn descriptor(&self, host_abi: u32, build: impl FnOnce() -> Plugin) -> *const PluginDescriptor {
        if abi::unpack_version(host_abi).0 != abi::ABI_MAJOR {
            return std::ptr::null();
        }
        quiet_panics();
        let exported = self.0.get_or_init(|| match catch_unwind(AssertUnwindSafe(|| export(build()))) {
            Ok(Ok(exported)) => Some(exported),
            Ok(Err(problem)) => {
                eprintln!("ptm plugin: cannot export its effects: {problem}");
                None
            }
            Err(_) => {
                eprintln!("ptm plugin: panicked while describing its effects");
                None
            }
        });
        exported.as_ref().map_or(std::ptr::null(), |e| &e.descriptor as *const PluginDescriptor)
    }
}

fn export(plugin: Plugin) -> Result<Exported, String> {
    let mut strings = Vec::new();
    let mut text = |s: &str| -> Result<*const c_char, String> {
        let c = CString::new(s).map_err(|_| format!("the text {s:?} contains a NUL byte"))?;
        // The CString's heap buffer does not move when the CString is moved into the vector.
        let ptr = c.as_ptr();
        strings.push(c);
        Ok(ptr)
    };
    let mut option_lists = Vec::new();
    let mut params = Vec::new();
    let mut param_lists = Vec::new();
    let mut effects = Vec::new();
    let mut slots = Vec::new();
    let plugin_name = text(&plugin.name)?;
    let plugin_version = text(&plugin.version)?;
    for effect in plugin.effects {
        let spec = effect.spec();
        let mut param_list: Vec<*const ParamDescriptor> = Vec::new();
        for p in &spec.params {
            let (kind, min, max, step, default) = match &p.kind {
                ParamSpecKind::Float { min, max, step, default } => {
                    (abi::PARAM_FLOAT, f64::from(*min), f64::from(*max), f64::from(*step), f64::from(*default))
                }
                ParamSpecKind::Int { min, max, default } => {
                    (abi::PARAM_INT, f64::from(*min), f64::from(*max), 1.0, f64::from(*default))
                }
                ParamSpecKind::Bool { default } => (abi::PARAM_BOOL, 0.0, 1.0, 1.0, f64::from(u8::from(*default))),
                ParamSpecKind::Choice { options, default } => {
                    (abi::PARAM_CHOICE, 0.0, options.len() as f64 - 1.0, 1.0, *default as f64)
                }
                ParamSpecKind::Colour { default: [r, g, b] } => {
                    let packed = u32::from(*r) << 16 | u32::from(*g) << 8 | u32::from(*b);
                    (abi::PARAM_COLOUR, 0.0, f64::from(0xFF_FFFFu32), 1.0, f64::from(packed))
                }
                ParamSpecKind::Path { .. } => (abi::PARAM_PATH, 0.0, 0.0, 0.0, 0.0),
                ParamSpecKind::Text { .. } => (abi::PARAM_TEXT, 0.0, 0.0, 0.0, 0.0),
            };
            let default_text = match &p.kind {
                ParamSpecKind::Path { default } | ParamSpecKind::Text { default } => text(default)?,
                _ => std::ptr::null(),
            };
            let options: Vec<*const c_char> = match &p.kind {
                ParamSpecKind::Choice { options, .. } => options.iter().map(|o| text(o)).collect::<Result<_, _>>()?,
                _ => Vec::new(),
            };
            let descriptor = Box::new(ParamDescriptor {
                struct_size: size_of::<ParamDescriptor>(),
                name: text(&p.name)?,
                label: text(&p.label)?,
                description: text(&p.description)?,
                kind,
                min,
                max,
                step,
                default,
                options: if options.is_empty() { std::ptr::null() } else { options.as_ptr() },
                option_count: options.len(),
                default_text,
            });
            option_lists.push(options);
            param_list.push(&*descriptor as *const ParamDescriptor);
            params.push(descriptor);
        }
        let slot = Box::new(EffectSlot { effect, spec: spec.clone() });
        let descriptor = Box::new(EffectDescriptor {
            struct_size: size_of::<EffectDescriptor>(),
            name: text(&spec.name)?,
            label: text(&spec.label)?,
            description: text(&spec.description)?,
            params: if param_list.is_empty() { std::ptr::null() } else { param_list.as_ptr() },
            param_count: param_list.len(),
            flags: spec.flags(),
            instance: &*slot as *const EffectSlot as *const c_void,
            render: Some(render_trampoline),
            output: match spec.output {
                Output::Rgba => abi::OUTPUT_RGBA,
                Output::Scalar { .. } => abi::OUTPUT_SCALAR,
            },
            scalar_min: match spec.output {
                Output::Scalar { min, .. } => min,
                Output::Rgba => 0.0,
            },
            scalar_max: match spec.output {
                Output::Scalar { max, .. } => max,
                Output::Rgba => 0.0,
            },
            colour_map: match spec.output {
                Output::Scalar { colour_map, .. } => colour_map.code(),
                Output::Rgba => 0,
            },
            prepare: Some(prepare_trampoline),
            release: Some(release_trampoline),
        });
        param_lists.push(param_list);
        slots.push(slot);
        effects.push(descriptor);
    }
    let effect_list: Vec<*const EffectDescriptor> = effects.iter().map(|e| &**e as *const EffectDescriptor).collect();
    let descriptor = PluginDescriptor {
        struct_size: size_of::<PluginDescriptor>(),
        abi_version: abi::ABI_VERSION,
        name: plugin_name,
        version: plugin_version,
        effects: effect_list.as_ptr(),
        effect_count: effect_list.len(),
    };
    Ok(Exported {
        descriptor,
        _strings: strings,
        _option_lists: option_lists,
        _params: params,
        _param_lists: param_lists,
        _effects: effects,
        _effect_list: effect_list,
        _slots: slots,
    })
}

/// Writes `message` as NUL-terminated UTF-8 into a request's error buffer (pointer and
/// capacity), cut at a character boundary if it does not fit.
fn report((error, capacity): (*mut u8, usize), message: &str) {
    if error.is_null() || capacity == 0 {
        return;
    }
    let mut len = message.len().min(capacity - 1);
    while !message.is_char_boundary(len) {
        len -= 1;
    }
    // SAFETY: the host promises `error` points at `capacity` writable bytes for the duration
    // of the call; we write `len + 1 ≤ capacity` of them.
    let buffer = unsafe { std::slice::from_raw_parts_mut(error, capacity) };
    buffer[..len].copy_from_slice(&message.as_bytes()[..len]);
    buffer[len] = 0;
}

std::thread_local! {
    /// Whether this thread is inside a call from the host ([`guarded`]).
    static IN_CALL: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
    /// Where the last panic of such a call happened, recorded by the hook of [`quiet_panics`].
    static PANIC_PLACE: std::cell::RefCell<Option<String>> = const { std::cell::RefCell::new(None) };
}

/// Wraps the panic hook of this library's copy of the standard library (a `cdylib` links its
/// own, separate from the host's): a panic inside a call from the host prints nothing and its
/// place is recorded, because the call catches it and the host prints one message; the
/// default hook would print one more per worker thread (and a backtrace each with
/// `RUST_BACKTRACE=1`). Panics elsewhere (the author's tests) go to the previous hook.
fn quiet_panics() {
    static INSTALLED: std::sync::Once = std::sync::Once::new();
    INSTALLED.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if IN_CALL.with(std::cell::Cell::get) {
                let place = info.location().map(|l| format!("{}:{}:{}", l.file(), l.line(), l.column()));
                PANIC_PLACE.with(|p| *p.borrow_mut() = place);
            } else {
                previous(info);
            }
        }));
    });
}

fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    let message = payload
        .downcast_ref::<&str>()
        .map(|s| (*s).to_owned())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic without a message".to_owned());
    match PANIC_PLACE.with(|p| p.borrow_mut().take()) {
        Some(place) => format!("{message} (at {place})"),
        None => message,
    }
}

/// Runs `call` for the effect of `instance`, turning errors and panics into a status and a
/// message in the error buffer.
fn guarded(error: (*mut u8, usize), call: impl FnOnce() -> Result<(), (Status, String)>) -> Status {
    let outer = IN_CALL.with(|c| c.replace(true));
    let outcome = catch_unwind(AssertUnwindSafe(call));
    IN_CALL.with(|c| c.set(outer));
    match outcome {
        Ok(Ok(())) => abi::STATUS_OK,
        Ok(Err((status, message))) => {
            report(error, &message);
            status
        }
        Err(payload) => {
            report(error, &format!("panicked: {}", panic_message(&*payload)));
            abi::STATUS_PANICKED
        }
    }
}

/// The render entry of every exported effect.
extern "C" fn render_trampoline(instance: *const c_void, request: *const RenderRequest) -> Status {
    if instance.is_null() || request.is_null() {
        return abi::STATUS_BAD_REQUEST;
    }
    // SAFETY: `instance` is the pointer `export` stored in this effect's descriptor: a live
    // `EffectSlot` owned by the exported statics, never freed.
    let slot = unsafe { &*(instance as *const EffectSlot) };
    // SAFETY: the host passes a request valid for the duration of the call (ABI rule); a 1.0
    // host cannot load this 1.1 library (version check), so at least the first 1.1 request is
    // there, which `struct_size` confirms before any field is used. `views` reads the fields
    // appended later only when `struct_size` covers them.
    let request = unsafe { &*request };
    if request.struct_size < abi::RENDER_REQUEST_1_1_SIZE {
        return abi::STATUS_BAD_REQUEST;
    }
    guarded((request.error, request.error_capacity), || {
        let bad = |message: String| (abi::STATUS_BAD_REQUEST, message);
        // SAFETY: the request's views are valid for the call (ABI rule); `views` checks every
        // pointer for null and every count against the model before making slices.
        let (input, out) = unsafe { views(request, &slot.spec) }.map_err(bad)?;
        let failed = |message| (abi::STATUS_ERROR, message);
        match out {
            Out::Rgba(out) => slot.effect.render(&input, out).map_err(failed),
            Out::Scalar(out) => slot.effect.render_scalar(&input, out).map_err(failed),
        }?;
        let non_finite = input.non_finite.into_inner();
        if non_finite > 0 && request.struct_size >= size_of::<RenderRequest>() && !request.non_finite.is_null() {
            // SAFETY: the host's counter for this call (ABI rule: valid for the call, not
            // shared with another call); `struct_size` says the field is there.
            unsafe { *request.non_finite += non_finite };
        }
        Ok(())
    })
}

/// The prepare entry of every exported effect (ABI 1.1).
extern "C" fn prepare_trampoline(
    instance: *const c_void,
    request: *const abi::PrepareRequest,
    state: *mut *const c_void,
) -> Status {
    if instance.is_null() || request.is_null() || state.is_null() {
        return abi::STATUS_BAD_REQUEST;
    }
    // SAFETY: as in `render_trampoline`.
    let slot = unsafe { &*(instance as *const EffectSlot) };
    // SAFETY: a request valid for the call (ABI rule), its size checked before use.
    let request = unsafe { &*request };
    if request.struct_size < size_of::<abi::PrepareRequest>() {
        return abi::STATUS_BAD_REQUEST;
    }
    guarded((request.error, request.error_capacity), || {
        let bad = |message: String| (abi::STATUS_BAD_REQUEST, message);
        // SAFETY: the request's pointers are valid for the call (ABI rule) and checked in
        // `prepare_views`.
        let input =
            unsafe { prepare_views(request.model, &slot.spec, (request.params, request.param_count), request.texts) }
                .map_err(bad)?;
        let made = slot.effect.prepare(&input).map_err(|message| (abi::STATUS_ERROR, message))?;
        // A thin pointer for the C side: the box of the (fat) boxed state.
        let made: *const c_void = made.map_or(std::ptr::null(), |m| Box::into_raw(Box::new(m)) as *const c_void);
        // SAFETY: the host passes a writable pointer for the state (ABI rule; null checked).
        unsafe { state.write(made) };
        Ok(())
    })
}

/// The release entry of every exported effect (ABI 1.1): frees a state `prepare` made.
extern "C" fn release_trampoline(_instance: *const c_void, state: *const c_void) {
    if state.is_null() {
        return;
    }
    // SAFETY: a non-null state is one `prepare_trampoline` made with `Box::into_raw` of a
    // `Box<State>`, and the host releases each state once (ABI rule). Dropping may run the
    // author's code: a panic there is caught, never unwinds into the host.
    let _ = catch_unwind(AssertUnwindSafe(|| drop(unsafe { Box::from_raw(state as *mut State) })));
}

/// Where a render writes: colours, or one value per pixel for scalar effects.
enum Out<'a> {
    Rgba(&'a mut [u8]),
    Scalar(&'a mut [f32]),
}

/// Makes the safe views of the map and parameters, checking what can be checked.
///
/// # Safety
/// `model`, if not null, must point at a model view whose pointers are valid for the counts
/// it gives, for `'a`; `params` must point at `count` values, and `texts`, if not null, at
/// `spec.params.len()` pointers, each null or a NUL-terminated string, for `'a`.
unsafe fn prepare_views<'a>(
    model: *const abi::ModelView,
    spec: &'a EffectSpec,
    (params, param_count): (*const f64, usize),
    texts: *const *const c_char,
) -> Result<PrepareInput<'a>, String> {
    if model.is_null() {
        return Err("the request has no model".into());
    }
    // SAFETY: non-null, and valid for the call by the caller's promise.
    let model = unsafe { &*model };
    if model.struct_size < size_of::<abi::ModelView>() {
        return Err(format!(
            "the model view is {} bytes, ABI 1.0 needs {}",
            model.struct_size,
            size_of::<abi::ModelView>()
        ));
    }
    let terms = model.terms as usize;
    let basis = match (model.basis, terms) {
        (abi::BASIS_PTM, 6) => Basis::Ptm,
        (abi::BASIS_HSH, 1 | 4 | 9 | 16) => Basis::Hsh { order: terms.isqrt() as u8 },
        _ => return Err(format!("unknown basis {} with {terms} terms", model.basis)),
    };
    let layout = match model.layout {
        abi::LAYOUT_LRGB => Layout::Lrgb,
        abi::LAYOUT_RGB => Layout::Rgb,
        abi::LAYOUT_LUM => Layout::Lum,
        other => return Err(format!("unknown colour layout {other}")),
    };
    let quantisation = match model.quantisation {
        abi::QUANT_PTM => Quantisation::Ptm,
        abi::QUANT_UNIT => Quantisation::Unit,
        other => return Err(format!("unknown quantisation {other}")),
    };
    let pixels = model.width as usize * model.height as usize;
    let plane_count = layout.channels() * terms;
    if model.coefficient_plane_count != plane_count || model.coefficient_planes.is_null() || plane_count > MAX_PLANES {
        return Err(format!("expected {plane_count} coefficient planes, got {}", model.coefficient_plane_count));
    }
    // SAFETY: a non-null array of `plane_count` pointers, by the caller's promise.
    let plane_pointers = unsafe { std::slice::from_raw_parts(model.coefficient_planes, plane_count) };
    let mut planes: [&[u8]; MAX_PLANES] = [&[]; MAX_PLANES];
    for (plane, &ptr) in planes.iter_mut().zip(plane_pointers) {
        if ptr.is_null() {
            return Err("a coefficient plane is null".into());
        }
        // SAFETY: each plane holds width·height bytes, by the caller's promise.
        *plane = unsafe { std::slice::from_raw_parts(ptr, pixels) };
    }
    // SAFETY (both closures): arrays of `count` pointers to `pixels` elements each, by the
    // caller's promise; every pointer is null-checked first.
    let three_planes = |ptrs: *const *const u8, count: usize| -> Result<Option<[&'a [u8]; 3]>, String> {
        if count == 0 || ptrs.is_null() {
            return Ok(None);
        }
        let ptrs = unsafe { std::slice::from_raw_parts(ptrs, count.min(3)) };
        if count != 3 || ptrs.iter().any(|p| p.is_null()) {
            return Err("expected three non-null colour planes".into());
        }
        Ok(Some([0, 1, 2].map(|c| unsafe { std::slice::from_raw_parts(ptrs[c], pixels) })))
    };
    let rgb = three_planes(model.rgb_planes, model.rgb_plane_count)?;
    if (layout == Layout::Lrgb) != rgb.is_some() {
        return Err("colour planes must be given for LRGB maps and only for them".into());
    }
    let normals = if model.normal_plane_count == 3 && !model.normal_planes.is_null() {
        // SAFETY: three pointers to planes of `pixels` i16 values, by the caller's promise.
        let ptrs = unsafe { std::slice::from_raw_parts(model.normal_planes, 3) };
        if ptrs.iter().any(|p| p.is_null()) {
            return Err("a normal plane is null".into());
        }
        Some([0, 1, 2].map(|c| unsafe { std::slice::from_raw_parts(ptrs[c], pixels) }))
    } else {
        None
    };
    if spec.needs_normals && normals.is_none() {
        return Err("the effect needs normals and the host gave none".into());
    }
    if param_count != spec.params.len() || (param_count > 0 && params.is_null()) {
        return Err(format!("expected {} parameter values, got {param_count}", spec.params.len()));
    }
    let params = if param_count == 0 {
        &[][..]
    } else {
        // SAFETY: non-null array of `param_count` values, by the caller's promise.
        unsafe { std::slice::from_raw_parts(params, param_count) }
    };
    let texts = if texts.is_null() {
        vec![""; param_count]
    } else {
        // SAFETY: `param_count` pointers, each null or a NUL-terminated string, by the
        // caller's promise.
        let pointers = unsafe { std::slice::from_raw_parts(texts, param_count) };
        pointers
            .iter()
            .map(|&p| {
                if p.is_null() {
                    return Ok("");
                }
                // SAFETY: a NUL-terminated string valid for `'a`, by the caller's promise.
                unsafe { std::ffi::CStr::from_ptr(p) }.to_str().map_err(|_| "a parameter text is not UTF-8".to_owned())
            })
            .collect::<Result<_, _>>()?
    };
    Ok(PrepareInput {
        model: ModelData {
            width: model.width,
            height: model.height,
            basis,
            layout,
            terms,
            quantisation,
            scale: &model.scale,
            bias: &model.bias,
            planes,
            rgb,
            normals,
            normal_one: model.normal_one,
        },
        spec,
        params,
        texts,
    })
}

/// Makes the safe views of a render request, checking what can be checked.
///
/// # Safety
/// Every non-null pointer in `request` (and in the model view and host services it points to)
/// must be valid for the counts the request gives, for the lifetime `'a`, the outputs must not
/// be aliased, and `state` must be null or a state this library's `prepare` made.
unsafe fn views<'a>(request: &'a RenderRequest, spec: &'a EffectSpec) -> Result<(RenderInput<'a>, Out<'a>), String> {
    // SAFETY: by the caller's promise.
    let base = unsafe { prepare_views(request.model, spec, (request.params, request.param_count), request.texts) }?;
    let (width, height) = (base.model.width, base.model.height);
    let r = request.region;
    let region = Region { x: r.x, y: r.y, width: r.width, height: r.height, step: r.step };
    let inside = |start: u32, len: u32, limit: u32| len > 0 && start.checked_add(len).is_some_and(|end| end <= limit);
    if r.step == 0 || !inside(r.x, r.width, width) || !inside(r.y, r.height, height) {
        return Err(format!("region {r:?} is not inside the {width}×{height} map"));
    }
    let last_row = request.first_row.checked_add(request.row_count);
    if last_row.is_none_or(|end| end > region.output_height()) {
        return Err(format!("rows {}+{} are outside the region", request.first_row, request.row_count));
    }
    let values = region.output_width() as usize * request.row_count as usize;
    let out = match spec.output {
        Output::Rgba => {
            if request.out.is_null() || request.out_len != values * 4 {
                return Err(format!("the output buffer holds {} bytes, the rows need {}", request.out_len, values * 4));
            }
            // SAFETY: non-null, `out_len` writable bytes owned by the host and not aliased
            // during the call, by the caller's promise.
            Out::Rgba(unsafe { std::slice::from_raw_parts_mut(request.out, request.out_len) })
        }
        Output::Scalar { .. } => {
            if request.scalar_out.is_null() || request.scalar_len != values {
                return Err(format!("the scalar buffer holds {} values, the rows need {values}", request.scalar_len));
            }
            // SAFETY: as above, `scalar_len` writable values.
            Out::Scalar(unsafe { std::slice::from_raw_parts_mut(request.scalar_out, request.scalar_len) })
        }
    };
    if request.weights.terms as usize != base.model.terms {
        return Err("the light weights do not match the basis".into());
    }
    // SAFETY: the host services, when given, live for the call.
    let host = unsafe { request.host.as_ref() }.filter(|h| h.struct_size >= size_of::<abi::HostServices>());
    // SAFETY: null, or a `Box<State>` this library's `prepare` made and the host keeps
    // unreleased while it renders with it.
    let state = unsafe { (request.state as *const State).as_ref() }.map(|b| &**b);
    // The host inputs appended within 1.1: absent (zero) from a host built before them.
    let (ambient, point_light, light_height) = if request.struct_size >= size_of::<RenderRequest>() {
        (request.ambient, request.point_light, request.light_height)
    } else {
        (0.0, [0.0; 3], 0.0)
    };
    let input = RenderInput {
        base,
        light: request.light,
        weights: FoldedWeights(request.weights),
        region,
        rows: request.first_row..request.first_row + request.row_count,
        host,
        state,
        ambient,
        point_light,
        light_height,
        non_finite: std::sync::atomic::AtomicUsize::new(0),
    };
    Ok((input, out))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::TestModel;

    struct Failing(bool);

    impl PluginEffect for Failing {
        fn spec(&self) -> EffectSpec {
            EffectSpec::new("failing", "Failing", "Fails or panics.")
        }

        fn render(&self, input: &RenderInput<'_>, _out: &mut [u8]) -> Result<(), String> {
            if self.0 {
                panic!("bug at width {}", input.width());
            }
            Err("no calibration".into())
        }
    }

    /// Renders with `fill_relit` and fails if any pixel's relit colour differs from
    /// `relit_rgb`'s for the same pixel (beyond float rounding), or if the index is wrong.
    struct RelitAgrees;

    impl PluginEffect for RelitAgrees {
        fn spec(&self) -> EffectSpec {
            EffectSpec::new("relit-agrees", "Relit agrees", "Checks fill_relit against relit_rgb.")
        }

        fn render(&self, input: &RenderInput<'_>, out: &mut [u8]) -> Result<(), String> {
            let mut worst = (0.0f32, 0usize);
            let mut visited = Vec::new();
            input.fill_relit(out, input.weights(), |index, rgb| {
                let want = input.relit_rgb(index, input.weights());
                for (got, want) in rgb.iter().zip(want) {
                    let gap = (got - want).abs() / want.abs().max(1.0);
                    if gap > worst.0 {
                        worst = (gap, index);
                    }
                }
                visited.push(index);
                [0, 0, 0, 255]
            });
            let region = input.region();
            let expected: Vec<usize> = input
                .rows()
                .flat_map(|j| {
                    (0..region.output_width()).map(move |i| input.index(region.source_column(i), region.source_row(j)))
                })
                .collect();
            if visited != expected {
                return Err("pixels visited out of order".into());
            }
            if worst.0 > 1e-5 {
                return Err(format!("relative gap {} at pixel {}", worst.0, worst.1));
            }
            Ok(())
        }
    }

    #[test]
    fn fill_relit_gives_what_relit_rgb_gives_for_every_layout_and_step() {
        let mut seed = 7u32;
        let mut byte = move || {
            seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (seed >> 24) as u8
        };
        // 601 columns: two full spans and a part one per row.
        let (width, height) = (601u32, 5u32);
        let n = (width * height) as usize;
        for layout in [Layout::Lrgb, Layout::Rgb, Layout::Lum] {
            let mut model = TestModel::uniform(width, height, 0, 0, 0);
            model.layout = layout;
            model.scale = [0.9, 1.1, 0.7, 1.3, 0.8, 1.0];
            model.bias = [120.0, 130.0, 128.0, 100.0, 90.0, 10.0];
            model.coefficients = (0..6 * layout.channels()).map(|_| (0..n).map(|_| byte()).collect()).collect();
            if layout == Layout::Lrgb {
                model.rgb = (0..3).map(|_| (0..n).map(|_| byte()).collect()).collect();
            }
            for step in [1, 2, 7] {
                let result = model.render_at_step(RelitAgrees, 0.3, -0.5, &[], step);
                assert!(result.is_ok(), "{layout:?} step {step}: {result:?}");
            }
        }
    }

    #[test]
    fn errors_and_panics_become_status_codes_with_messages() {
        let model = TestModel::uniform(3, 2, 0, 0, 10);
        assert_eq!(model.render(Failing(false), 0.0, 0.0, &[]).unwrap_err(), "status -1: no calibration");
        let panicked = model.render(Failing(true), 0.0, 0.0, &[]).unwrap_err();
        assert!(panicked.starts_with("status -2: panicked: bug at width 3 (at "), "{panicked}");
        assert!(panicked.contains("export.rs:"), "the place of the panic: {panicked}");
    }

    #[test]
    fn long_messages_are_cut_at_a_character_boundary() {
        let mut buffer = [0xAAu8; 6];
        let request = RenderRequest {
            struct_size: size_of::<RenderRequest>(),
            model: std::ptr::null(),
            light: [0.0, 0.0, 1.0],
            weights: abi::FoldedWeights::default(),
            region: abi::RegionC { x: 0, y: 0, width: 1, height: 1, step: 1 },
            first_row: 0,
            row_count: 1,
            params: std::ptr::null(),
            param_count: 0,
            out: std::ptr::null_mut(),
            out_len: 0,
            error: buffer.as_mut_ptr(),
            error_capacity: buffer.len(),
            host: std::ptr::null(),
            texts: std::ptr::null(),
            state: std::ptr::null(),
            scalar_out: std::ptr::null_mut(),
            scalar_len: 0,
            ambient: 0.0,
            point_light: [0.0; 3],
            light_height: 0.0,
            non_finite: std::ptr::null_mut(),
        };
        report((request.error, request.error_capacity), "abcdé!");
        // "abcd" + the two bytes of é would need 7 bytes with the NUL: é is dropped whole.
        assert_eq!(&buffer[..5], b"abcd\0");
        // A null model is refused as a bad request, not dereferenced.
        let slot = EffectSlot { effect: Box::new(Failing(false)), spec: Failing(false).spec() };
        let status = render_trampoline(&slot as *const EffectSlot as *const c_void, &request);
        assert_eq!(status, abi::STATUS_BAD_REQUEST);
    }

    #[test]
    fn descriptors_are_refused_to_another_major() {
        let cell = ExportCell::new();
        assert!(cell.descriptor(abi::pack_version(2, 0), || Plugin::new("p", "0").effect(Failing(false))).is_null());
        let descriptor = cell.descriptor(abi::ABI_VERSION, || Plugin::new("p", "0").effect(Failing(false)));
        assert!(!descriptor.is_null());
    }
}
