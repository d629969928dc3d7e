//! Which model plane each Relight plane is (docs/formats.md §4, §6.13).
//!
//! Relight's `ptm` terms come in order of degree, 1, x, y, x², xy, y² (Relight's
//! `lightWeightsPtm`, OpenLIME's `PTM.lightWeights`); HP's are x², y², xy, x, y, 1. `hsh` terms
//! are in the order of docs/formats.md §3.3. For `rgb`, plane 3k + c is term k of colour c; for
//! `lrgb`, planes 0..2 are the base colour and plane 3 + k is luminance term k.

use ptm_core::{Basis, Layout};

/// HP's term index of each Relight `ptm` term: 1 → a5, x → a3, y → a4, x² → a0, xy → a2, y² → a1.
pub const HP_TERM_OF_RELIGHT: [usize; 6] = [5, 3, 4, 0, 2, 1];

/// What one Relight plane holds, in model terms.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlaneRole {
    /// Colour channel 0..2 of an LRGB map.
    Colour(usize),
    /// Term `term` (model order) of coefficient channel `channel`.
    Term {
        /// Coefficient channel (0 for luminance).
        channel: usize,
        /// Term index in the model's basis order.
        term: usize,
    },
}

/// The role of each Relight plane, for `relight_terms` terms per channel of `basis`.
pub fn plane_roles(basis: Basis, layout: Layout, relight_terms: usize) -> Vec<PlaneRole> {
    let model_term = |r: usize| match basis {
        Basis::Ptm => HP_TERM_OF_RELIGHT[r],
        _ => r,
    };
    match layout {
        Layout::Rgb => (0..relight_terms)
            .flat_map(|r| (0..3).map(move |c| PlaneRole::Term { channel: c, term: model_term(r) }))
            .collect(),
        Layout::Lrgb | Layout::Lum => (0..3)
            .map(PlaneRole::Colour)
            .chain((0..relight_terms).map(|r| PlaneRole::Term { channel: 0, term: model_term(r) }))
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ptm_core::Light;

    #[test]
    fn relight_ptm_order_maps_onto_hp_weights() {
        // Relight's monomials by degree, written out independently of the map above.
        let relight = |x: f32, y: f32| [1.0, x, y, x * x, x * y, y * y];
        for (x, y) in [(0.3, -0.2), (-0.7, 0.5), (0.1, 0.9)] {
            let hp = Basis::Ptm.weights(Light::new(x, y));
            for (r, w) in relight(x, y).iter().enumerate() {
                assert!((hp.as_slice()[HP_TERM_OF_RELIGHT[r]] - w).abs() < 1e-6, "term {r}");
            }
        }
    }

    #[test]
    fn rgb_planes_are_term_major_and_lrgb_starts_with_colour() {
        let rgb = plane_roles(Basis::Hsh { order: 2 }, Layout::Rgb, 4);
        assert_eq!(rgb.len(), 12);
        assert_eq!(rgb[7], PlaneRole::Term { channel: 1, term: 2 });
        let lrgb = plane_roles(Basis::Ptm, Layout::Lrgb, 6);
        assert_eq!(lrgb[2], PlaneRole::Colour(2));
        assert_eq!(lrgb[3], PlaneRole::Term { channel: 0, term: 5 });
        assert_eq!(lrgb[8], PlaneRole::Term { channel: 0, term: 1 });
    }
}
