//! Sphere environment mapping (the seed's eqs. (2)–(8)): the environment seen in the
//! reflection of the view about each recovered normal colours the specular lighting.

use std::sync::Arc;

use ptm_core::{NORMAL_ONE, ReflectanceMap};

use super::shared::{Phong, ambient_param, normal_rows, phong_params};
use super::specular::PhongPrepared;
use crate::sphere_map::{GENERATED, Pyramid, generated_pyramid, sphere_coordinates_turned};
use crate::{Effect, EffectError, EffectInfo, Locality, ParamDesc, Params, Prepared, memory};

const SCENE: &str = "scene";
const IMAGE: &str = "image";
const REFLECTANCE: &str = "reflectance";
const ROTATION: &str = "rotation";
const STRENGTH: &str = "strength";

/// out = E · L · (k_d · colour / 255 + k_s · (N·H)^n), E = 1 − strength + strength · env(R),
/// as the seed's Java viewer factors the environment colour into its specular and directional
/// lighting. The environment lookup does not depend on the light (the view is fixed on +z), so
/// `prepare` computes E for every pixel once; the "reflectance" control picks a level of the
/// map's blur pyramid, and the rotation turns the environment about Z.
///
/// Normals already cached on the map are used. Otherwise the effect computes them a band of
/// rows at a time and keeps its own, x and y only (z follows from them), rather than caching
/// them whole on the map: E and the normals then take 7 bytes a pixel instead of 9, which keeps
/// the effect within twice the map plus the output (an LRGB PTM map is 9 bytes a pixel).
pub struct EnvironmentMap {
    info: EffectInfo,
}

impl EnvironmentMap {
    pub(crate) fn new() -> Self {
        let mut params = vec![ambient_param()];
        params.extend(phong_params(0.8, 0.4, 30.0));
        params.extend([
            ParamDesc::choice(
                SCENE,
                "Scene",
                "A generated environment map (called `environment` before).",
                &GENERATED,
                0,
            ),
            ParamDesc::path(IMAGE, "Image", "A sphere-map image (PNG or JPEG) to use instead of the generated ones."),
            ParamDesc::float(
                REFLECTANCE,
                "Reflectance",
                "Roughness: 0 mirrors the environment sharply, 1 shows it blurred and down-sampled.",
                0.0,
                1.0,
                0.01,
                0.3,
            ),
            ParamDesc::float(
                ROTATION,
                "Rotation",
                "Turns the environment about the view axis, in degrees.",
                0.0,
                360.0,
                1.0,
                0.0,
            ),
            ParamDesc::float(
                STRENGTH,
                "Strength",
                "How much the environment colours the surface.",
                0.0,
                1.0,
                0.01,
                1.0,
            ),
        ]);
        Self {
            info: EffectInfo {
                name: "environment".into(),
                label: "Environment mapping".into(),
                description: "Reflects a surrounding environment (sky, studio or a sphere-map image) in the recovered normals, mixed with specular lighting."
                    .into(),
                params,
                follows_light: true,
                // It computes normals of its own when the map has none cached (see above).
                needs_normals: false,
                locality: Locality::Pointwise,
            },
        }
    }
}

impl Effect for EnvironmentMap {
    fn info(&self) -> &EffectInfo {
        &self.info
    }

    fn prepare(&self, map: &Arc<ReflectanceMap>, params: &Params) -> Result<Box<dyn Prepared>, EffectError> {
        // Three colour bytes per pixel, and x and y of the normals (four) unless they are cached.
        let per_pixel = if map.has_normals() { 3 } else { 7 };
        memory::check(&self.info.name, "environment colours and normals", (map.pixel_count() * per_pixel) as u64)?;
        let path = params.text(IMAGE);
        let loaded;
        let pyramid: &Pyramid = if path.is_empty() {
            generated_pyramid(params.text(SCENE)).ok_or_else(|| EffectError::Resource {
                effect: self.info.name.clone(),
                message: format!("no generated environment map '{}'", params.text(SCENE)),
            })?
        } else {
            loaded = Pyramid::new(load(&self.info.name, path)?);
            &loaded
        };
        let (env, own_normals) = environment_planes(map, pyramid, params);
        Ok(Box::new(PhongPrepared {
            map: Arc::clone(map),
            params: params.clone(),
            phong: Phong::new(params),
            env: Some(env),
            own_normals,
        }))
    }
}

#[cfg(feature = "image-files")]
fn load(effect: &str, path: &str) -> Result<crate::sphere_map::SphereMap, EffectError> {
    crate::sphere_map::SphereMap::from_file(std::path::Path::new(path))
        .map_err(|message| EffectError::Resource { effect: effect.to_owned(), message })
}

#[cfg(not(feature = "image-files"))]
fn load(effect: &str, path: &str) -> Result<crate::sphere_map::SphereMap, EffectError> {
    Err(EffectError::Resource {
        effect: effect.to_owned(),
        message: format!("cannot read {path}: this build has no image support (feature `image-files`)"),
    })
}

/// Pixels per band of rows (a few of the normal solver's parallel bands, so that both threads
/// have work; about 1.5 MB of normals at a time when they are computed here).
const BAND_PIXELS: usize = 1 << 18;

/// E for every pixel as R, G, B planes (255 = 1), and the effect's own normals (x and y) when
/// the map has none cached.
fn environment_planes(
    map: &ReflectanceMap,
    pyramid: &Pyramid,
    params: &Params,
) -> ([Vec<u8>; 3], Option<[Vec<i16>; 2]>) {
    let roughness = params.float(REFLECTANCE);
    let turn = params.float(ROTATION).to_radians().sin_cos();
    let strength = params.float(STRENGTH);
    let (n, width, height) = (map.pixel_count(), map.width() as usize, map.height() as usize);
    let mut planes = [vec![0u8; n], vec![0u8; n], vec![0u8; n]];
    let cached = map.has_normals().then(|| map.normals().planes());
    let mut own = cached.is_none().then(|| [vec![0i16; n], vec![0i16; n]]);
    let band_rows = (BAND_PIXELS / width.max(1)).max(1);
    for start in (0..height).step_by(band_rows) {
        let rows = start..(start + band_rows).min(height);
        let normals = normal_rows(map, cached, rows.clone());
        let span = rows.start * width..rows.end * width;
        if let Some([x, y]) = &mut own {
            x[span.clone()].copy_from_slice(&normals[0]);
            y[span.clone()].copy_from_slice(&normals[1]);
        }
        type Row<'r> = ((&'r mut [u8], &'r mut [u8]), &'r mut [u8]);
        let fill_row = |(y, ((r, g), b)): (usize, Row<'_>)| {
            // Written out per coordinate, not with `array::map`: the mapped closures were not
            // inlined in this per-pixel loop.
            let [nx, ny, nz] = [&normals[0][y * width..], &normals[1][y * width..], &normals[2][y * width..]];
            let byte = |v: f32| crate::kernels::to_byte(255.0 * (1.0 - strength + strength * v));
            for x in 0..r.len() {
                let normal =
                    [f32::from(nx[x]) / NORMAL_ONE, f32::from(ny[x]) / NORMAL_ONE, f32::from(nz[x]) / NORMAL_ONE];
                let (s, t) = sphere_coordinates_turned(normal, turn);
                let e = pyramid.sample(roughness, s, t);
                (r[x], g[x], b[x]) = (byte(e[0]), byte(e[1]), byte(e[2]));
            }
        };
        let [r, g, b] = planes.each_mut().map(|p| &mut p[span.clone()]);
        #[cfg(feature = "parallel")]
        {
            use rayon::prelude::*;
            // Indexed parallel rows: `par_bridge` handed them out one at a time through a lock.
            r.par_chunks_mut(width)
                .zip(g.par_chunks_mut(width))
                .zip(b.par_chunks_mut(width))
                .enumerate()
                .for_each(fill_row);
        }
        #[cfg(not(feature = "parallel"))]
        r.chunks_mut(width).zip(g.chunks_mut(width)).zip(b.chunks_mut(width)).enumerate().for_each(fill_row);
    }
    (planes, own)
}
