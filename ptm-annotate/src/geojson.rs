//! Export as GeoJSON-like JSON: a `FeatureCollection` whose coordinates are map pixels (x to
//! the right, y down, from the image's top-left corner) rather than longitude and latitude, so
//! that GIS tools and scripts can read the shapes; the properties carry colour, note,
//! measurements and the view each annotation was made under.
//!
//! Points, polylines, polygons and rectangles become `Point`, `LineString` and `Polygon`
//! geometries (rings closed, as GeoJSON wants); a text label is a `Point` with a `text`
//! property.

use serde_json::{Value, json};

use crate::{Annotations, Measurement, Shape};

/// The annotations as a JSON value.
pub fn export(set: &Annotations) -> Value {
    let features: Vec<Value> = set
        .items
        .iter()
        .map(|a| {
            let xy = |p: &crate::Point| json!([p.x, p.y]);
            let geometry = match &a.shape {
                Shape::Point(p) | Shape::Text { at: p, .. } => json!({ "type": "Point", "coordinates": xy(p) }),
                Shape::Polyline(points) => {
                    json!({ "type": "LineString", "coordinates": points.iter().map(xy).collect::<Vec<_>>() })
                }
                Shape::Polygon(_) | Shape::Rectangle { .. } => {
                    let mut ring: Vec<Value> = a.shape.vertices().iter().map(xy).collect();
                    if let Some(first) = ring.first().cloned() {
                        ring.push(first);
                    }
                    json!({ "type": "Polygon", "coordinates": [ring] })
                }
            };
            let m = Measurement::of(&a.shape, set.scale.as_ref());
            let mut properties = json!({
                "id": a.id,
                "kind": a.shape.kind(),
                "colour": a.colour.hex(),
                "note": a.note,
                "length_px": m.length_pixels,
            });
            let p = properties.as_object_mut().expect("an object");
            if let Shape::Text { text, .. } = &a.shape {
                p.insert("text".into(), json!(text));
            }
            if let Some(area) = m.area_pixels {
                p.insert("area_px2".into(), json!(area));
            }
            if let (Some(length), Some(unit)) = (m.length_units, &m.unit) {
                p.insert("length".into(), json!(length));
                p.insert("unit".into(), json!(unit));
            }
            if let Some(area) = m.area_units {
                p.insert("area".into(), json!(area));
            }
            if let Some(under) = &a.made_under {
                let params: serde_json::Map<String, Value> =
                    under.params.iter().map(|(k, v)| (k.to_owned(), json!(v.to_string()))).collect();
                p.insert(
                    "made_under".into(),
                    json!({
                        "light": [under.light.lu(), under.light.lv()],
                        "effect": under.effect,
                        "params": params,
                    }),
                );
            }
            json!({ "type": "Feature", "geometry": geometry, "properties": properties })
        })
        .collect();
    let mut out = json!({
        "type": "FeatureCollection",
        "coordinates": "map pixels: x right, y down, from the top-left corner of the image",
        "features": features,
    });
    if let Some(scale) = &set.scale {
        out["scale"] = json!({ "units_per_pixel": scale.units_per_pixel, "unit": scale.unit });
    }
    out
}

/// The annotations as pretty-printed JSON text.
pub fn export_string(set: &Annotations) -> String {
    serde_json::to_string_pretty(&export(set)).expect("JSON values always print")
}

/// Where an image's GeoJSON export goes: `IMAGE.annotations.geojson` beside it.
pub fn export_path(image: &std::path::Path) -> std::path::PathBuf {
    crate::store::beside(image, ".annotations.geojson")
}

/// Writes the export to `path` atomically (the old file stays whole on any failure).
pub fn save(set: &Annotations, path: &std::path::Path) -> Result<(), crate::AnnotationError> {
    crate::store::write_file(path, export_string(set).as_bytes())
}

#[cfg(test)]
mod tests {
    use ptm_core::Light;
    use ptm_transforms::{ParamValue, Params};

    use super::*;
    use crate::{Colour, MadeUnder, Point, Scale};

    #[test]
    fn every_shape_becomes_a_feature_with_pixel_coordinates() {
        let mut set = Annotations { scale: Some(Scale::new(0.5, "mm").unwrap()), ..Annotations::default() };
        set.add(Shape::Point(Point::new(1.0, 2.0)), Colour::RED, "pin");
        set.add(Shape::Polyline(vec![Point::new(0.0, 0.0), Point::new(6.0, 8.0)]), Colour::RED, "");
        set.add(Shape::Rectangle { from: Point::new(0.0, 0.0), to: Point::new(2.0, 3.0) }, Colour::CYAN, "");
        let mut params = Params::default();
        params.set("gain", ParamValue::Float(2.0));
        set.add_made_under(
            Shape::Text { at: Point::new(4.0, 4.0), text: "A".into() },
            Colour::WHITE,
            "",
            Some(MadeUnder { light: Light::new(0.5, 0.0), effect: "specular".into(), params }),
        );
        let text = export_string(&set);
        let v: Value = serde_json::from_str(&text).unwrap();
        assert_eq!(v["type"], "FeatureCollection");
        assert_eq!(v["scale"]["unit"], "mm");
        let f = v["features"].as_array().unwrap();
        assert_eq!(f.len(), 4);
        assert_eq!(f[0]["geometry"], json!({ "type": "Point", "coordinates": [1.0, 2.0] }));
        assert_eq!(f[0]["properties"]["note"], "pin");
        assert_eq!(f[0]["properties"]["colour"], "#e62828ff");
        assert_eq!(f[1]["geometry"]["type"], "LineString");
        assert_eq!(f[1]["properties"]["length_px"], 10.0);
        assert_eq!(f[1]["properties"]["length"], 5.0);
        let ring = f[2]["geometry"]["coordinates"][0].as_array().unwrap();
        assert_eq!(ring.len(), 5, "closed ring");
        assert_eq!(ring[0], ring[4]);
        assert_eq!(f[2]["properties"]["area_px2"], 6.0);
        assert_eq!(f[2]["properties"]["area"], 1.5);
        assert_eq!(f[3]["properties"]["text"], "A");
        assert_eq!(f[3]["properties"]["made_under"]["effect"], "specular");
        assert_eq!(f[3]["properties"]["made_under"]["params"]["gain"], "2");
        assert_eq!(f[3]["properties"]["made_under"]["light"], json!([0.5, 0.0]));
    }
}
