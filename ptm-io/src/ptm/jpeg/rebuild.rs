//! The checked compression block and the rebuilding of planes from decoded streams
//! (docs/formats.md §1.5): order, prediction with plane inversion, side information.

use std::ops::Range;

use crate::ReadErrorKind;
use crate::ptm::header::CompressionHeader;

/// Transform 1: the reference is inverted (255 − R) before it predicts [RTIV ptm.h:468].
const PLANE_INVERSION: i64 = 1;
/// Transform 2: motion compensation, which no reader implements.
const MOTION_COMPENSATION: i64 = 2;
/// One side-information record: a big-endian u32 pixel index and the replacement sample.
const SIDE_INFO_RECORD: usize = 5;

/// How one plane is read and rebuilt.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct PlaneRecipe {
    /// Where its JPEG stream lies in the body.
    pub stream: Range<usize>,
    /// Where its side information lies in the body.
    pub side_info: Range<usize>,
    /// The plane it is predicted from, if any.
    pub reference: Option<usize>,
    /// Whether the reference is inverted before predicting.
    pub invert: bool,
}

/// The compression block, checked: every plane's byte ranges and the order of rebuilding.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct RebuildPlan {
    /// One recipe per plane, in plane-index order.
    pub planes: Vec<PlaneRecipe>,
    /// Plane indices in the order they are rebuilt.
    pub sequence: Vec<usize>,
}

fn corrupt(problem: String) -> ReadErrorKind {
    ReadErrorKind::Corrupt { offset: None, problem: format!("header: {problem}") }
}

/// A size from the header as a byte count: negative or unaddressable values are errors.
fn byte_count(value: i64, what: &str, plane: usize) -> Result<usize, ReadErrorKind> {
    usize::try_from(value).map_err(|_| corrupt(format!("the {what} of plane {plane} is {value}, not a byte count")))
}

impl RebuildPlan {
    /// Checks the compression block of a file of `format` and lays out its body.
    pub fn from_header(format: &str, c: &CompressionHeader) -> Result<Self, ReadErrorKind> {
        let n = c.order.len();
        let unsupported = |reason: String| ReadErrorKind::Unsupported { format: format.to_owned(), reason };
        for i in 0..n {
            match c.transforms[i] {
                0 | PLANE_INVERSION => {}
                MOTION_COMPENSATION => {
                    return Err(unsupported(format!(
                        "plane {i} uses motion compensation (transform 2), which no PTM reader implements"
                    )));
                }
                t => {
                    return Err(corrupt(format!(
                        "the transform of plane {i} is {t}; the known ones are 0 (none), 1 (plane inversion) and 2 \
                         (motion compensation)"
                    )));
                }
            }
            if c.motion_x[i] != 0 || c.motion_y[i] != 0 {
                return Err(unsupported(format!(
                    "plane {i} has the motion vector ({}, {}); motion compensation is implemented by no PTM reader",
                    c.motion_x[i], c.motion_y[i]
                )));
            }
        }

        // order[i] is the rank at which plane i is rebuilt; it must be a permutation of 0..n.
        let mut sequence = vec![None; n];
        for (i, &rank) in c.order.iter().enumerate() {
            let slot = usize::try_from(rank)
                .ok()
                .and_then(|r| sequence.get_mut(r))
                .ok_or_else(|| corrupt(format!("the order of plane {i} is {rank}, outside 0..{}", n - 1)))?;
            if let Some(other) = slot.replace(i) {
                return Err(corrupt(format!(
                    "the order line is not a permutation: planes {other} and {i} both have rank {rank}"
                )));
            }
        }
        let sequence: Vec<usize> =
            sequence.into_iter().map(|s| s.expect("n distinct ranks in 0..n fill n slots")).collect();

        let mut planes = Vec::with_capacity(n);
        let mut offset = 0usize;
        let mut advance = |len: usize, what: &str, i: usize| -> Result<Range<usize>, ReadErrorKind> {
            let end = offset
                .checked_add(len)
                .ok_or_else(|| corrupt(format!("the {what} of plane {i} makes the body larger than memory")))?;
            let range = offset..end;
            offset = end;
            Ok(range)
        };
        for i in 0..n {
            let reference = match c.reference[i] {
                -1 => None,
                r => {
                    let r = usize::try_from(r).ok().filter(|&r| r < n).ok_or_else(|| {
                        corrupt(format!("plane {i} is predicted from plane {r}, which does not exist (0..{})", n - 1))
                    })?;
                    if r == i {
                        return Err(corrupt(format!("plane {i} is predicted from itself")));
                    }
                    if c.order[r] > c.order[i] {
                        return Err(corrupt(format!(
                            "plane {i} (rank {}) is predicted from plane {r}, which is not rebuilt yet (rank {})",
                            c.order[i], c.order[r]
                        )));
                    }
                    Some(r)
                }
            };
            let stream_len = byte_count(c.compressed_size[i], "JPEG size", i)?;
            let side_len = byte_count(c.side_info_size[i], "side-information size", i)?;
            if side_len % SIDE_INFO_RECORD != 0 {
                return Err(corrupt(format!(
                    "the side-information size of plane {i} is {side_len}, not a multiple of {SIDE_INFO_RECORD}"
                )));
            }
            let stream = advance(stream_len, "JPEG size", i)?;
            let side_info = advance(side_len, "side-information size", i)?;
            planes.push(PlaneRecipe { stream, side_info, reference, invert: c.transforms[i] == PLANE_INVERSION });
        }
        Ok(Self { planes, sequence })
    }

    /// The body's length: every stream and its side information.
    pub fn body_len(&self) -> usize {
        self.planes.last().map_or(0, |p| p.side_info.end)
    }

    /// Rebuilds the decoded planes in place, in rebuild order: prediction from the reference
    /// (inverted if asked), then side information. The planes are already flipped top-down
    /// (prediction is per pixel, so flipping first changes nothing), so side-information
    /// indices, which count JPEG scanlines from the bottom row, are flipped too. Returns how many
    /// records pointed past the last pixel and were ignored (as Pera's reader does).
    pub fn rebuild(&self, planes: &mut [Vec<u8>], side_info: &[&[u8]], width: usize) -> usize {
        let mut ignored = 0;
        for &i in &self.sequence {
            let recipe = &self.planes[i];
            if let Some(r) = recipe.reference {
                let (target, reference) = two_planes(planes, i, r);
                predict(target, reference, recipe.invert);
            }
            ignored += apply_side_info(&mut planes[i], side_info[i], width);
        }
        ignored
    }
}

/// The plane `target` mutably and `reference` shared; they differ (checked by the plan).
fn two_planes(planes: &mut [Vec<u8>], target: usize, reference: usize) -> (&mut [u8], &[u8]) {
    if target < reference {
        let (low, high) = planes.split_at_mut(reference);
        (&mut low[target], &high[0])
    } else {
        let (low, high) = planes.split_at_mut(target);
        (&mut high[0], &low[reference])
    }
}

/// residual + reference − 128, modulo 256: the residual is a byte centred on 128 (Pera and
/// relight wrap; docs/formats.md §1.5 "Wrapping").
fn predict(residual: &mut [u8], reference: &[u8], invert: bool) {
    let flip = if invert { 255 } else { 0 };
    for (p, &r) in residual.iter_mut().zip(reference) {
        *p = p.wrapping_add(r ^ flip).wrapping_sub(128);
    }
}

/// Overwrites the samples that the side information lists in a top-down plane of `width`
/// columns; returns how many records were out of range.
fn apply_side_info(plane: &mut [u8], records: &[u8], width: usize) -> usize {
    let height = plane.len() / width;
    let mut ignored = 0;
    for record in records.chunks_exact(SIDE_INFO_RECORD) {
        let index = u32::from_be_bytes([record[0], record[1], record[2], record[3]]) as usize;
        let (row_from_bottom, column) = (index / width, index % width);
        if row_from_bottom < height {
            plane[(height - 1 - row_from_bottom) * width + column] = record[4];
        } else {
            ignored += 1;
        }
    }
    ignored
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(n: usize) -> CompressionHeader {
        CompressionHeader {
            parameter: 90,
            transforms: vec![0; n],
            motion_x: vec![0; n],
            motion_y: vec![0; n],
            order: (0..n as i64).collect(),
            reference: vec![-1; n],
            compressed_size: vec![10; n],
            side_info_size: vec![0; n],
        }
    }

    fn problem(c: &CompressionHeader) -> String {
        RebuildPlan::from_header("PTM_FORMAT_JPEG_LRGB", c).unwrap_err().to_string()
    }

    #[test]
    fn plain_plan_lays_streams_back_to_back() {
        let mut c = header(9);
        c.side_info_size[1] = 5;
        let plan = RebuildPlan::from_header("F", &c).unwrap();
        assert_eq!(plan.planes[1].stream, 10..20);
        assert_eq!(plan.planes[1].side_info, 20..25);
        assert_eq!(plan.planes[2].stream, 25..35);
        assert_eq!(plan.body_len(), 95);
        assert_eq!(plan.sequence, (0..9).collect::<Vec<_>>());
    }

    #[test]
    fn bad_blocks_are_refused_with_reasons() {
        let mut c = header(9);
        c.transforms[4] = 2;
        assert!(problem(&c).contains("plane 4 uses motion compensation"));
        let mut c = header(9);
        c.motion_y[3] = 1;
        assert!(problem(&c).contains("motion vector (0, 1)"));
        let mut c = header(9);
        c.transforms[0] = 7;
        assert!(problem(&c).contains("transform of plane 0 is 7"));
        let mut c = header(9);
        c.order[2] = 1;
        assert!(problem(&c).contains("not a permutation: planes 1 and 2 both have rank 1"));
        let mut c = header(9);
        c.order[2] = 9;
        assert!(problem(&c).contains("order of plane 2 is 9, outside 0..8"));
        let mut c = header(9);
        c.reference[5] = 5;
        assert!(problem(&c).contains("plane 5 is predicted from itself"));
        let mut c = header(9);
        c.reference[2] = 6;
        assert!(problem(&c).contains("plane 2 (rank 2) is predicted from plane 6, which is not rebuilt yet (rank 6)"));
        let mut c = header(9);
        c.reference[2] = 9;
        assert!(problem(&c).contains("does not exist"));
        let mut c = header(9);
        c.compressed_size[8] = -4;
        assert!(problem(&c).contains("JPEG size of plane 8 is -4"));
        let mut c = header(9);
        c.side_info_size[8] = 6;
        assert!(problem(&c).contains("side-information size of plane 8 is 6, not a multiple of 5"));
        let mut c = header(9);
        c.compressed_size[0] = i64::MAX;
        c.compressed_size[1] = i64::MAX;
        c.compressed_size[2] = i64::MAX;
        assert!(problem(&c).contains("larger than memory"));
    }

    #[test]
    fn rebuild_predicts_in_order_with_inversion_and_side_info() {
        // Plane 0 is rebuilt last, from plane 2 inverted; plane 2 from plane 1.
        let mut c = header(3);
        c.order = vec![2, 0, 1];
        c.reference = vec![2, -1, 1];
        c.transforms = vec![1, 0, 0];
        let plan = RebuildPlan::from_header("F", &c).unwrap();
        assert_eq!(plan.sequence, [1, 2, 0]);
        let mut planes = vec![vec![128, 0, 200], vec![10, 250, 3], vec![130, 140, 128]];
        let side_2 = [0, 0, 0, 2, 77];
        let side_0 = [0, 0, 0, 0, 9, 0xff, 0xff, 0xff, 0xff, 1];
        let ignored = plan.rebuild(&mut planes, &[&side_0, &[], &side_2], 3);
        assert_eq!(ignored, 1);
        // plane 2 = residual + plane 1 − 128 (mod 256), then sample 2 := 77.
        assert_eq!(planes[2], [12, 6, 77]); // 140 + 250 − 128 = 262 ≡ 6
        // plane 0 = residual + (255 − plane 2) − 128, then sample 0 := 9.
        let p2 = planes[2].clone();
        let expect: Vec<u8> = [128u8, 0, 200]
            .iter()
            .zip(&p2)
            .map(|(&d, &r)| ((d as i32 + 255 - r as i32 - 128).rem_euclid(256)) as u8)
            .collect();
        assert_eq!(planes[0][1..], expect[1..]);
        assert_eq!(planes[0][0], 9);
        assert_eq!(planes[1], [10, 250, 3]);
    }

    #[test]
    fn side_info_counts_rows_from_the_bottom() {
        // 2 columns × 3 rows, top-down: index 1 is the bottom row's second pixel, index 4 the top
        // row's first, index 6 is past the end.
        let mut plane = vec![0u8; 6];
        let records = [0, 0, 0, 1, 11, 0, 0, 0, 4, 44, 0, 0, 0, 6, 66];
        assert_eq!(apply_side_info(&mut plane, &records, 2), 1);
        assert_eq!(plane, [44, 0, 0, 0, 0, 11]);
    }
}
