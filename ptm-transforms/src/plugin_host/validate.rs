//! Reads a plugin's C descriptors into host types, checking every rule of the ABI: sizes,
//! bounded counts, null pointers, terminated UTF-8 of bounded length, names, flags and ranges.
#![allow(unsafe_code)]

use std::collections::HashSet;
use std::ffi::{c_char, c_void};

use ptm_plugin_api::abi::{self, EffectDescriptor, ParamDescriptor, PluginDescriptor, RenderFn};

use crate::{ParamDesc, ParamKind};

/// Where a descriptor is wrong, and how.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Problem {
    pub(crate) place: String,
    pub(crate) problem: String,
}

fn problem(place: impl Into<String>, problem: impl Into<String>) -> Problem {
    Problem { place: place.into(), problem: problem.into() }
}

/// A checked plugin.
#[derive(Debug)]
pub(crate) struct RawPlugin {
    pub(crate) name: String,
    pub(crate) version: String,
    pub(crate) effects: Vec<RawEffect>,
}

/// A checked effect, with what the adapter needs to call it.
#[derive(Debug)]
pub(crate) struct RawEffect {
    pub(crate) name: String,
    pub(crate) label: String,
    pub(crate) description: String,
    pub(crate) params: Vec<ParamDesc>,
    pub(crate) flags: u32,
    pub(crate) instance: *const c_void,
    pub(crate) render: RenderFn,
    /// ABI 1.1: scalar output, coloured by the host; `None` for colour output.
    pub(crate) scalar: Option<ScalarOutput>,
    /// ABI 1.1: the prepare step and its release, if the effect has them.
    pub(crate) prepare: Option<(abi::PrepareFn, Option<abi::ReleaseFn>)>,
}

/// How a scalar effect's values are coloured by default.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct ScalarOutput {
    pub(crate) min: f32,
    pub(crate) max: f32,
    pub(crate) colour_map: crate::colour_map::ColourMap,
}

/// The parameters the host adds to a scalar effect (so a plugin may not declare them).
pub(crate) use crate::colour_map::SCALAR_PARAMS;

/// The parameters the host adds to an effect with an input flag (so it may not declare them).
pub(crate) const HOST_INPUT_PARAMS: [(u32, &str); 2] = [
    (abi::FLAG_AMBIENT, crate::effects::shared::AMBIENT),
    (abi::FLAG_POINT_LIGHT, crate::effects::point_light::HEIGHT),
];

/// Reads a structure of which the plugin filled `size` bytes: the fields past them (added by a
/// later minor version than the plugin's) are zero, which every structure of the ABI defines
/// as "absent" (null pointers, no function, 0 values).
///
/// # Safety
/// `ptr` must point at `size` readable bytes, and `T` must be a `#[repr(C)]` structure of the
/// ABI, for which all-zero bytes are a valid value.
unsafe fn read_prefix<T>(ptr: *const T, size: usize) -> T {
    let mut out = std::mem::MaybeUninit::<T>::zeroed();
    // SAFETY: at most `size_of::<T>()` bytes are copied from `size` readable bytes into `out`,
    // which is zeroed beyond; all-zero is a valid `T` by the caller's promise.
    unsafe {
        std::ptr::copy_nonoverlapping(ptr.cast::<u8>(), out.as_mut_ptr().cast::<u8>(), size.min(size_of::<T>()));
        out.assume_init()
    }
}

/// Parameter kinds with their upper limits on integers: the ABI carries values as f64, and
/// plugins read ints as i32.
const INT_LIMIT: f64 = i32::MAX as f64;
/// Float limits larger than this are a mistake, not a range.
const FLOAT_LIMIT: f64 = 1e12;
/// The longest default path a plugin may declare, in bytes.
const MAX_PATH_LEN: usize = 4096;

/// Reads a NUL-terminated UTF-8 string of at most `max` bytes without scanning further.
///
/// # Safety
/// `ptr`, if not null, must point at readable bytes up to its NUL or `max + 1` bytes,
/// whichever comes first.
unsafe fn bounded_str(ptr: *const c_char, max: usize, place: &str, what: &str) -> Result<String, Problem> {
    if ptr.is_null() {
        return Err(problem(place, format!("the {what} is a null pointer")));
    }
    let mut bytes = Vec::new();
    for i in 0..=max {
        // SAFETY: within the bytes the caller promises readable; we stop at the first NUL.
        let b = unsafe { *ptr.add(i) } as u8;
        if b == 0 {
            return String::from_utf8(bytes).map_err(|e| {
                problem(
                    place,
                    format!("the {what} is not valid UTF-8 (bad byte at offset {})", e.utf8_error().valid_up_to()),
                )
            });
        }
        bytes.push(b);
    }
    Err(problem(place, format!("the {what} is longer than {max} bytes (or not NUL-terminated)")))
}

/// Checks a name used on the command line and in saved state.
fn check_name(name: &str, place: &str, what: &str) -> Result<(), Problem> {
    let first_ok = name.chars().next().is_some_and(|c| c.is_ascii_lowercase() || c.is_ascii_digit());
    if !first_ok || !name.chars().all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '-' || c == '_') {
        return Err(problem(
            place,
            format!(
                "the {what} '{name}' must start with a lower-case letter or digit and use only a-z, 0-9, '-' and '_'"
            ),
        ));
    }
    Ok(())
}

/// Reads a pointer array of `count` entries, each checked for null.
///
/// # Safety
/// `ptr`, if not null, must point at `count` readable pointers.
unsafe fn pointers<T>(ptr: *const *const T, count: usize, place: &str, what: &str) -> Result<Vec<*const T>, Problem> {
    if count == 0 {
        return Ok(Vec::new());
    }
    if ptr.is_null() {
        return Err(problem(place, format!("{count} {what}s are declared but the array is a null pointer")));
    }
    // SAFETY: non-null, `count` entries by the caller's promise.
    let entries = unsafe { std::slice::from_raw_parts(ptr, count) }.to_vec();
    if let Some(i) = entries.iter().position(|p| p.is_null()) {
        return Err(problem(place, format!("{what} {i} is a null pointer")));
    }
    Ok(entries)
}

/// Reads and checks a whole plugin descriptor.
///
/// # Safety
/// `descriptor` must be non-null and point at a descriptor of this ABI major whose pointers
/// are valid for the counts it gives, for the life of the process.
pub(crate) unsafe fn read_plugin(descriptor: *const PluginDescriptor) -> Result<RawPlugin, Problem> {
    // SAFETY: by the caller's promise; `struct_size` is read first, and the 1.0 fields only
    // after it says they are there.
    let size = unsafe { (*descriptor).struct_size };
    if size < size_of::<PluginDescriptor>() {
        return Err(problem(
            "plugin descriptor",
            format!("its struct_size is {size}, ABI 1.0 needs at least {}", size_of::<PluginDescriptor>()),
        ));
    }
    // SAFETY: at least the 1.0 fields are present (checked above).
    let d = unsafe { &*descriptor };
    let (major, minor) = abi::unpack_version(d.abi_version);
    if major != abi::ABI_MAJOR || minor > abi::ABI_MINOR {
        return Err(problem("plugin descriptor", format!("it says ABI {major}.{minor}, unlike its version function")));
    }
    let place = "plugin descriptor";
    // SAFETY (both): strings of the descriptor, valid by the caller's promise.
    let name = unsafe { bounded_str(d.name, abi::MAX_LABEL_LEN, place, "plugin name") }?;
    let version = unsafe { bounded_str(d.version, abi::MAX_NAME_LEN, place, "plugin version") }?;
    if d.effect_count == 0 || d.effect_count > abi::MAX_EFFECTS {
        return Err(problem(
            place,
            format!("it declares {} effects; 1 to {} are allowed", d.effect_count, abi::MAX_EFFECTS),
        ));
    }
    // SAFETY: the effect array, `effect_count` entries by the caller's promise.
    let effect_ptrs = unsafe { pointers(d.effects, d.effect_count, place, "effect") }?;
    let mut effects = Vec::new();
    let mut names = HashSet::new();
    for (i, ptr) in effect_ptrs.into_iter().enumerate() {
        // SAFETY: a non-null effect descriptor of the plugin.
        let effect = unsafe { read_effect(ptr, i) }?;
        if !names.insert(effect.name.clone()) {
            return Err(problem(
                format!("effect {i}"),
                format!("the name '{}' is used by another effect of this plugin", effect.name),
            ));
        }
        effects.push(effect);
    }
    Ok(RawPlugin { name, version, effects })
}

/// # Safety
/// `ptr` must be a non-null effect descriptor whose pointers are valid for its counts.
unsafe fn read_effect(ptr: *const EffectDescriptor, index: usize) -> Result<RawEffect, Problem> {
    let mut place = format!("effect {index}");
    // SAFETY: non-null by the caller's promise; the size is read before the other fields.
    let size = unsafe { (*ptr).struct_size };
    if size < abi::EFFECT_DESCRIPTOR_1_0_SIZE {
        return Err(problem(
            place,
            format!("its struct_size is {size}, ABI 1.0 needs at least {}", abi::EFFECT_DESCRIPTOR_1_0_SIZE),
        ));
    }
    // SAFETY: `size` ≥ the 1.0 size bytes are there (the plugin's own struct); later fields
    // read as zero: absent.
    let e = unsafe { read_prefix(ptr, size) };
    // SAFETY: the effect's strings, valid by the caller's promise.
    let name = unsafe { bounded_str(e.name, abi::MAX_NAME_LEN, &place, "effect name") }?;
    check_name(&name, &place, "effect name")?;
    place = format!("effect {index} ('{name}')");
    // SAFETY (both): as above.
    let label = unsafe { bounded_str(e.label, abi::MAX_LABEL_LEN, &place, "label") }?;
    let description = unsafe { bounded_str(e.description, abi::MAX_DESCRIPTION_LEN, &place, "description") }?;
    if label.trim().is_empty() {
        return Err(problem(place, "the label is empty"));
    }
    if e.flags & !abi::KNOWN_FLAGS != 0 {
        return Err(problem(place, format!("unknown flags {:#x}", e.flags & !abi::KNOWN_FLAGS)));
    }
    let Some(render) = e.render else {
        return Err(problem(place, "the render function is a null pointer"));
    };
    if e.param_count > abi::MAX_PARAMS {
        return Err(problem(
            place,
            format!("it declares {} parameters; at most {} are allowed", e.param_count, abi::MAX_PARAMS),
        ));
    }
    // SAFETY: the parameter array, `param_count` entries by the caller's promise.
    let param_ptrs = unsafe { pointers(e.params, e.param_count, &place, "parameter") }?;
    let mut params = Vec::new();
    for (i, p) in param_ptrs.into_iter().enumerate() {
        // SAFETY: a non-null parameter descriptor of the effect.
        let param = unsafe { read_param(p, &format!("{place}, parameter {i}")) }?;
        if params.iter().any(|q: &ParamDesc| q.name == param.name) {
            return Err(problem(place, format!("two parameters are named '{}'", param.name)));
        }
        params.push(param);
    }
    let scalar = match e.output {
        abi::OUTPUT_RGBA => None,
        abi::OUTPUT_SCALAR => {
            use crate::colour_map::ColourMap;
            let colour_map = match e.colour_map {
                abi::COLOUR_MAP_VIRIDIS => ColourMap::Viridis,
                abi::COLOUR_MAP_COOL_WARM => ColourMap::CoolWarm,
                abi::COLOUR_MAP_GREY => ColourMap::Grey,
                other => return Err(problem(place, format!("unknown colour map {other}"))),
            };
            let (min, max) = (e.scalar_min, e.scalar_max);
            if !(min.is_finite() && max.is_finite() && min < max && (max - min) < FLOAT_LIMIT as f32) {
                return Err(problem(place, format!("the scalar range {min} to {max} must be finite with min < max")));
            }
            if let Some(taken) = params.iter().find(|p| SCALAR_PARAMS.contains(&p.name.as_str())) {
                return Err(problem(
                    place,
                    format!("the parameter name '{}' is the host's for scalar output", taken.name),
                ));
            }
            Some(ScalarOutput { min, max, colour_map })
        }
        other => return Err(problem(place, format!("unknown output kind {other}"))),
    };
    for (flag, name) in HOST_INPUT_PARAMS {
        if e.flags & flag != 0 && params.iter().any(|p| p.name == name) {
            return Err(problem(place, format!("the parameter name '{name}' is the host's for the input it asks for")));
        }
    }
    let prepare = e.prepare.map(|p| (p, e.release));
    Ok(RawEffect { name, label, description, params, flags: e.flags, instance: e.instance, render, scalar, prepare })
}

/// # Safety
/// `ptr` must be a non-null parameter descriptor whose pointers are valid for its counts.
unsafe fn read_param(ptr: *const ParamDescriptor, place: &str) -> Result<ParamDesc, Problem> {
    // SAFETY: non-null by the caller's promise; the size is read before the other fields.
    let size = unsafe { (*ptr).struct_size };
    if size < abi::PARAM_DESCRIPTOR_1_0_SIZE {
        return Err(problem(
            place,
            format!("its struct_size is {size}, ABI 1.0 needs at least {}", abi::PARAM_DESCRIPTOR_1_0_SIZE),
        ));
    }
    // SAFETY: `size` ≥ the 1.0 size bytes are there; later fields read as zero: absent.
    let p = unsafe { read_prefix(ptr, size) };
    // SAFETY: the parameter's strings, valid by the caller's promise.
    let name = unsafe { bounded_str(p.name, abi::MAX_NAME_LEN, place, "parameter name") }?;
    check_name(&name, place, "parameter name")?;
    let place = &format!("{place} ('{name}')");
    // SAFETY (both): as above.
    let label = unsafe { bounded_str(p.label, abi::MAX_LABEL_LEN, place, "label") }?;
    let description = unsafe { bounded_str(p.description, abi::MAX_DESCRIPTION_LEN, place, "description") }?;
    if label.trim().is_empty() {
        return Err(problem(place, "the label is empty"));
    }
    let numbers = [p.min, p.max, p.step, p.default];
    if numbers.iter().any(|v| !v.is_finite()) {
        return Err(problem(place, "min, max, step and default must be finite numbers"));
    }
    let integral = |v: f64| v.fract() == 0.0;
    let kind = match p.kind {
        abi::PARAM_FLOAT => {
            if p.min.abs() > FLOAT_LIMIT || p.max.abs() > FLOAT_LIMIT {
                return Err(problem(place, format!("the range {} to {} is beyond ±{FLOAT_LIMIT:e}", p.min, p.max)));
            }
            if p.min >= p.max {
                return Err(problem(place, format!("min ({}) must be below max ({})", p.min, p.max)));
            }
            if !(p.step > 0.0 && p.step <= p.max - p.min) {
                return Err(problem(place, format!("the step {} must be above 0 and at most max − min", p.step)));
            }
            ParamKind::Float { min: p.min as f32, max: p.max as f32, step: p.step as f32 }
        }
        abi::PARAM_INT => {
            if !(integral(p.min) && integral(p.max)) || p.min.abs() > INT_LIMIT || p.max.abs() > INT_LIMIT {
                return Err(problem(place, "min and max of an integer parameter must be whole numbers within ±2³¹"));
            }
            if p.min >= p.max {
                return Err(problem(place, format!("min ({}) must be below max ({})", p.min, p.max)));
            }
            ParamKind::Int { min: p.min as i64, max: p.max as i64 }
        }
        abi::PARAM_BOOL => ParamKind::Bool,
        abi::PARAM_CHOICE => {
            if p.option_count == 0 || p.option_count > abi::MAX_OPTIONS {
                return Err(problem(
                    place,
                    format!("{} options; 1 to {} are allowed", p.option_count, abi::MAX_OPTIONS),
                ));
            }
            // SAFETY: the option array, `option_count` entries by the caller's promise.
            let ptrs = unsafe { pointers(p.options, p.option_count, place, "option") }?;
            let mut options: Vec<String> = Vec::new();
            for (i, o) in ptrs.into_iter().enumerate() {
                // SAFETY: a non-null option string.
                let option = unsafe { bounded_str(o, abi::MAX_NAME_LEN, place, &format!("option {i}")) }?;
                check_name(&option, place, "option")?;
                if options.contains(&option) {
                    return Err(problem(place, format!("the option '{option}' appears twice")));
                }
                options.push(option);
            }
            ParamKind::Choice { options }
        }
        abi::PARAM_COLOUR => ParamKind::Colour,
        abi::PARAM_PATH => ParamKind::Path,
        abi::PARAM_TEXT => ParamKind::Text,
        other => return Err(problem(place, format!("unknown parameter kind {other}"))),
    };
    let default = match &kind {
        ParamKind::Float { min, max, .. } if (f64::from(*min)..=f64::from(*max)).contains(&p.default) => {
            crate::ParamValue::Float(p.default as f32)
        }
        ParamKind::Int { min, max } if integral(p.default) && (*min as f64..=*max as f64).contains(&p.default) => {
            crate::ParamValue::Int(p.default as i64)
        }
        ParamKind::Bool if p.default == 0.0 || p.default == 1.0 => crate::ParamValue::Bool(p.default == 1.0),
        ParamKind::Choice { options }
            if integral(p.default) && p.default >= 0.0 && (p.default as usize) < options.len() =>
        {
            crate::ParamValue::Choice(options[p.default as usize].clone())
        }
        ParamKind::Colour if integral(p.default) && (0.0..=f64::from(0xFF_FFFFu32)).contains(&p.default) => {
            let packed = p.default as u32;
            crate::ParamValue::Colour([(packed >> 16) as u8, (packed >> 8) as u8, packed as u8])
        }
        ParamKind::Path | ParamKind::Text => {
            let text = if p.default_text.is_null() {
                String::new()
            } else {
                // SAFETY: a string of the descriptor, valid by the caller's promise.
                unsafe { bounded_str(p.default_text, MAX_PATH_LEN, place, "default text") }?
            };
            if kind == ParamKind::Path { crate::ParamValue::Path(text) } else { crate::ParamValue::Text(text) }
        }
        _ => return Err(problem(place, format!("the default {} is not a valid value of the parameter", p.default))),
    };
    Ok(ParamDesc { name, label, description, kind, default })
}

#[cfg(test)]
mod tests {
    use super::*;

    extern "C" fn no_render(_: *const c_void, _: *const abi::RenderRequest) -> abi::Status {
        abi::STATUS_OK
    }

    fn float_param(name: &'static std::ffi::CStr) -> ParamDescriptor {
        ParamDescriptor {
            struct_size: size_of::<ParamDescriptor>(),
            name: name.as_ptr(),
            label: c"Gain".as_ptr(),
            description: c"How much.".as_ptr(),
            kind: abi::PARAM_FLOAT,
            min: 0.0,
            max: 2.0,
            step: 0.1,
            default: 1.0,
            options: std::ptr::null(),
            option_count: 0,
            default_text: std::ptr::null(),
        }
    }

    fn effect(params: &[*const ParamDescriptor]) -> EffectDescriptor {
        EffectDescriptor {
            struct_size: size_of::<EffectDescriptor>(),
            name: c"test-effect".as_ptr(),
            label: c"Test".as_ptr(),
            description: c"A test.".as_ptr(),
            params: params.as_ptr(),
            param_count: params.len(),
            flags: abi::FLAG_POINTWISE,
            instance: std::ptr::null(),
            render: Some(no_render),
            output: abi::OUTPUT_RGBA,
            scalar_min: 0.0,
            scalar_max: 0.0,
            colour_map: 0,
            prepare: None,
            release: None,
        }
    }

    fn plugin(effects: &[*const EffectDescriptor]) -> PluginDescriptor {
        PluginDescriptor {
            struct_size: size_of::<PluginDescriptor>(),
            abi_version: abi::ABI_VERSION,
            name: c"test".as_ptr(),
            version: c"1".as_ptr(),
            effects: effects.as_ptr(),
            effect_count: effects.len(),
        }
    }

    /// Reads a plugin with one effect with one parameter, after `edit` spoils something.
    fn read_with(
        edit: impl FnOnce(&mut PluginDescriptor, &mut EffectDescriptor, &mut ParamDescriptor),
    ) -> Result<RawPlugin, Problem> {
        let mut p = float_param(c"gain");
        let mut e = effect(&[]);
        e.params = std::ptr::null();
        let mut d = plugin(&[]);
        d.effect_count = 1;
        edit(&mut d, &mut e, &mut p);
        // Point the arrays at the real locals unless the edit spoiled them on purpose.
        let params = [&p as *const ParamDescriptor];
        if e.param_count == 1 {
            e.params = params.as_ptr();
        }
        let effects = [&e as *const EffectDescriptor];
        if !d.effects.is_null() && d.effect_count == 1 {
            d.effects = effects.as_ptr();
        }
        // SAFETY: every pointer points into locals that outlive the call.
        unsafe { read_plugin(&d) }
    }

    fn fails_with(text: &str, edit: impl FnOnce(&mut PluginDescriptor, &mut EffectDescriptor, &mut ParamDescriptor)) {
        let err = read_with(edit).expect_err("descriptor accepted");
        assert!(err.problem.contains(text) || err.place.contains(text), "{err:?} does not mention '{text}'");
    }

    #[test]
    fn a_good_descriptor_reads_back() {
        let plugin = read_with(|_, e, _| e.param_count = 1).unwrap();
        assert_eq!(plugin.name, "test");
        let effect = &plugin.effects[0];
        assert_eq!((effect.name.as_str(), effect.label.as_str()), ("test-effect", "Test"));
        assert_eq!(effect.params[0].kind, ParamKind::Float { min: 0.0, max: 2.0, step: 0.1 });
        assert_eq!(effect.params[0].default, crate::ParamValue::Float(1.0));
    }

    #[test]
    fn sizes_and_counts_are_checked() {
        fails_with("struct_size", |d, _, _| d.struct_size = 8);
        fails_with("struct_size", |_, e, _| e.struct_size = 8);
        fails_with("struct_size", |_, e, p| {
            e.param_count = 1;
            p.struct_size = 0;
        });
        fails_with("0 effects", |d, _, _| d.effect_count = 0);
        fails_with("1000 effects", |d, _, _| d.effect_count = 1000);
        fails_with("65 parameters", |_, e, _| e.param_count = 65);
        fails_with("null pointer", |d, _, _| d.effects = std::ptr::null());
        fails_with("null pointer", |_, e, _| e.render = None);
        fails_with("unknown flags", |_, e, _| e.flags = 1 << 30);
        fails_with("says ABI", |d, _, _| d.abi_version = abi::pack_version(1, abi::ABI_MINOR + 1));
    }

    #[test]
    fn strings_are_checked() {
        static INVALID_UTF8: [u8; 4] = [b'a', 0xFF, b'b', 0];
        fails_with("not valid UTF-8", |_, e, _| e.label = INVALID_UTF8.as_ptr().cast());
        fails_with("null pointer", |_, e, _| e.name = std::ptr::null());
        fails_with("must start with", |_, e, _| e.name = c"Has Spaces".as_ptr());
        fails_with("must start with", |_, e, _| e.name = c"".as_ptr());
        fails_with("label is empty", |_, e, _| e.label = c"  ".as_ptr());
        static LONG: [u8; 200] = {
            let mut s = [b'a'; 200];
            s[199] = 0;
            s
        };
        fails_with("longer than 64 bytes", |_, e, _| e.name = LONG.as_ptr().cast());
    }

    #[test]
    fn ranges_are_checked() {
        let with_param = |edit: fn(&mut ParamDescriptor)| {
            move |_: &mut PluginDescriptor, e: &mut EffectDescriptor, p: &mut ParamDescriptor| {
                e.param_count = 1;
                edit(p);
            }
        };
        fails_with("must be below max", with_param(|p| p.min = 3.0));
        fails_with("finite", with_param(|p| p.max = f64::NAN));
        fails_with("step", with_param(|p| p.step = 0.0));
        fails_with("default", with_param(|p| p.default = 5.0));
        fails_with("beyond", with_param(|p| p.max = 1e300));
        fails_with(
            "whole numbers",
            with_param(|p| {
                p.kind = abi::PARAM_INT;
                p.min = 0.5;
            }),
        );
        fails_with(
            "default",
            with_param(|p| {
                p.kind = abi::PARAM_BOOL;
                p.default = 0.5;
            }),
        );
        fails_with(
            "default",
            with_param(|p| {
                p.kind = abi::PARAM_COLOUR;
                p.default = f64::from(0x0100_0000u32);
            }),
        );
        fails_with("0 options", with_param(|p| p.kind = abi::PARAM_CHOICE));
        fails_with("unknown parameter kind", with_param(|p| p.kind = 17));
    }

    #[test]
    fn descriptors_of_abi_1_0_read_with_the_1_1_fields_absent() {
        let plugin = read_with(|_, e, p| {
            e.param_count = 1;
            e.struct_size = abi::EFFECT_DESCRIPTOR_1_0_SIZE;
            p.struct_size = abi::PARAM_DESCRIPTOR_1_0_SIZE;
            // Past the 1.0 size: never read, whatever it holds.
            e.output = 77;
            e.prepare = Some(no_prepare);
        })
        .unwrap();
        assert_eq!(plugin.effects[0].scalar, None);
        assert!(plugin.effects[0].prepare.is_none());
        fails_with("struct_size", |_, e, _| e.struct_size = abi::EFFECT_DESCRIPTOR_1_0_SIZE - 8);
    }

    #[test]
    fn scalar_output_is_checked() {
        let plugin = read_with(|_, e, _| {
            e.output = abi::OUTPUT_SCALAR;
            e.scalar_max = 90.0;
            e.colour_map = abi::COLOUR_MAP_COOL_WARM;
        })
        .unwrap();
        let scalar = plugin.effects[0].scalar.unwrap();
        assert_eq!((scalar.min, scalar.max, scalar.colour_map), (0.0, 90.0, crate::colour_map::ColourMap::CoolWarm));
        fails_with("unknown output kind", |_, e, _| e.output = 9);
        fails_with("unknown colour map", |_, e, _| {
            e.output = abi::OUTPUT_SCALAR;
            e.scalar_max = 1.0;
            e.colour_map = 9;
        });
        fails_with("min < max", |_, e, _| e.output = abi::OUTPUT_SCALAR);
        fails_with("the host's for scalar output", |_, e, p| {
            e.output = abi::OUTPUT_SCALAR;
            e.scalar_max = 1.0;
            e.param_count = 1;
            p.name = c"range-min".as_ptr();
        });
    }

    extern "C" fn no_prepare(_: *const c_void, _: *const abi::PrepareRequest, _: *mut *const c_void) -> abi::Status {
        abi::STATUS_OK
    }

    #[test]
    fn path_parameters_read_their_default_text() {
        let plugin = read_with(|_, e, p| {
            e.param_count = 1;
            p.kind = abi::PARAM_PATH;
            p.default_text = c"tables/gain.txt".as_ptr();
        })
        .unwrap();
        assert_eq!(plugin.effects[0].params[0].kind, ParamKind::Path);
        assert_eq!(plugin.effects[0].params[0].default, crate::ParamValue::Path("tables/gain.txt".into()));
    }

    #[test]
    fn text_parameters_read_their_default_text() {
        let plugin = read_with(|_, e, p| {
            e.param_count = 1;
            p.kind = abi::PARAM_TEXT;
            p.default_text = c"a = 1, b".as_ptr();
        })
        .unwrap();
        assert_eq!(plugin.effects[0].params[0].kind, ParamKind::Text);
        assert_eq!(plugin.effects[0].params[0].default, crate::ParamValue::Text("a = 1, b".into()));
        let empty = read_with(|_, e, p| {
            e.param_count = 1;
            p.kind = abi::PARAM_TEXT;
        })
        .unwrap();
        assert_eq!(empty.effects[0].params[0].default, crate::ParamValue::Text(String::new()));
    }

    #[test]
    fn the_host_s_input_parameters_may_not_be_declared_by_an_effect_that_asks_for_them() {
        fails_with("'ambient' is the host's", |_, e, p| {
            e.flags |= abi::FLAG_AMBIENT;
            e.param_count = 1;
            p.name = c"ambient".as_ptr();
        });
        fails_with("'height' is the host's", |_, e, p| {
            e.flags |= abi::FLAG_POINT_LIGHT;
            e.param_count = 1;
            p.name = c"height".as_ptr();
        });
        // Without the flag the names are the effect's own.
        assert!(
            read_with(|_, e, p| {
                e.param_count = 1;
                p.name = c"height".as_ptr();
            })
            .is_ok()
        );
    }

    #[test]
    fn duplicate_names_are_refused() {
        let p = float_param(c"gain");
        let q = float_param(c"gain");
        let params = [&p as *const ParamDescriptor, &q];
        let e = effect(&params);
        let f = effect(&[]);
        let effects = [&e as *const EffectDescriptor];
        let d = plugin(&effects);
        // SAFETY: pointers into locals that outlive the call.
        let err = unsafe { read_plugin(&d) }.unwrap_err();
        assert!(err.problem.contains("two parameters are named 'gain'"), "{err:?}");
        let effects = [&f as *const EffectDescriptor, &f];
        let d = plugin(&effects);
        // SAFETY: as above.
        let err = unsafe { read_plugin(&d) }.unwrap_err();
        assert!(err.problem.contains("used by another effect"), "{err:?}");
    }

    #[test]
    fn choices_read_back_with_their_default() {
        let options = [c"shade".as_ptr(), c"curvature".as_ptr()];
        let mut p = float_param(c"mode");
        p.kind = abi::PARAM_CHOICE;
        p.options = options.as_ptr();
        p.option_count = 2;
        p.min = 0.0;
        p.max = 1.0;
        p.default = 1.0;
        let params = [&p as *const ParamDescriptor];
        let e = effect(&params);
        let effects = [&e as *const EffectDescriptor];
        let d = plugin(&effects);
        // SAFETY: pointers into locals that outlive the call.
        let read = unsafe { read_plugin(&d) }.unwrap();
        assert_eq!(read.effects[0].params[0].default, crate::ParamValue::Choice("curvature".into()));
        let duplicate = [c"shade".as_ptr(), c"shade".as_ptr()];
        p.options = duplicate.as_ptr();
        let params = [&p as *const ParamDescriptor];
        let e = effect(&params);
        let effects = [&e as *const EffectDescriptor];
        let d = plugin(&effects);
        // SAFETY: as above.
        let err = unsafe { read_plugin(&d) }.unwrap_err();
        assert!(err.problem.contains("appears twice"), "{err:?}");
    }
}
