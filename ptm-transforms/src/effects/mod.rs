//! The built-in effects. Adding one is one new file here plus one line in [`builtins`].

use std::sync::Arc;

use crate::Effect;

mod detail_enhancement;
mod diffuse_gain;
mod directional;
mod environment;
mod normal_usm;
mod normals;
pub(crate) mod point_light;
pub mod shared;
mod specular;
mod usm;

/// Every built-in effect, the default (directional light) first.
pub fn builtins() -> Vec<Arc<dyn Effect>> {
    vec![
        Arc::new(directional::Directional::new()),
        Arc::new(specular::Specular::new()),
        Arc::new(diffuse_gain::DiffuseGain::new()),
        Arc::new(point_light::PointLight::new()),
        Arc::new(environment::EnvironmentMap::new()),
        Arc::new(normals::Normals::new()),
        Arc::new(normal_usm::NormalUsm::new()),
        Arc::new(usm::Usm::new(usm::Source::Image)),
        Arc::new(usm::Usm::new(usm::Source::Luminance)),
        Arc::new(usm::Usm::new(usm::Source::Coefficients)),
        Arc::new(detail_enhancement::DetailEnhancement::new()),
    ]
}
