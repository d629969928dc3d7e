//! Low-pass filters for the unsharp-masking modes and the environment-map pyramid.
//!
//! RTIViewer's low pass is an iterated box filter (docs/peer-viewers.md §3.5); a few passes of
//! a box approach a Gaussian. Each pass is separable and uses running sums, so its cost does not
//! depend on the radius. Edges repeat the border pixel.

/// Blurs a `width × height` plane in place with `passes` box filters of side 2·radius + 1.
pub fn box_blur(plane: &mut [f32], width: usize, height: usize, radius: usize, passes: usize) {
    assert_eq!(plane.len(), width * height, "plane size");
    if radius == 0 || width == 0 || height == 0 {
        return;
    }
    for _ in 0..passes {
        horizontal(plane, width, radius);
        vertical(plane, width, height, radius);
    }
}

fn horizontal(plane: &mut [f32], width: usize, radius: usize) {
    let blur_row = |row: &mut [f32]| {
        let src = row.to_vec();
        let at = |i: isize| src[i.clamp(0, width as isize - 1) as usize];
        let r = radius as isize;
        let inv = 1.0 / (2 * radius + 1) as f32;
        let mut sum: f32 = (-r..=r).map(at).sum();
        for (x, o) in row.iter_mut().enumerate() {
            *o = sum * inv;
            let x = x as isize;
            sum += at(x + r + 1) - at(x - r);
        }
    };
    #[cfg(feature = "parallel")]
    {
        use rayon::prelude::*;
        plane.par_chunks_mut(width).for_each(blur_row);
    }
    #[cfg(not(feature = "parallel"))]
    plane.chunks_mut(width).for_each(blur_row);
}

fn vertical(plane: &mut [f32], width: usize, height: usize, radius: usize) {
    // Column strips in parallel; inside a strip a running sum of rows slides down.
    const STRIP: usize = 256;
    let src = plane.to_vec();
    let r = radius as isize;
    let inv = 1.0 / (2 * radius + 1) as f32;
    let strips: Vec<usize> = (0..width).step_by(STRIP).collect();
    let blur_strip = |x0: usize| -> Vec<f32> {
        let w = STRIP.min(width - x0);
        let row = |y: isize| {
            let y = y.clamp(0, height as isize - 1) as usize;
            &src[y * width + x0..y * width + x0 + w]
        };
        let mut sum = vec![0.0f32; w];
        for dy in -r..=r {
            for (s, v) in sum.iter_mut().zip(row(dy)) {
                *s += v;
            }
        }
        let mut out = vec![0.0f32; w * height];
        for (y, o) in out.chunks_exact_mut(w).enumerate() {
            for (o, s) in o.iter_mut().zip(&sum) {
                *o = s * inv;
            }
            let y = y as isize;
            for ((s, a), b) in sum.iter_mut().zip(row(y + r + 1)).zip(row(y - r)) {
                *s += a - b;
            }
        }
        out
    };
    #[cfg(feature = "parallel")]
    let done: Vec<Vec<f32>> = {
        use rayon::prelude::*;
        strips.par_iter().map(|&x0| blur_strip(x0)).collect()
    };
    #[cfg(not(feature = "parallel"))]
    let done: Vec<Vec<f32>> = strips.iter().map(|&x0| blur_strip(x0)).collect();
    for (&x0, strip) in strips.iter().zip(&done) {
        let w = STRIP.min(width - x0);
        for (y, s) in strip.chunks_exact(w).enumerate() {
            plane[y * width + x0..y * width + x0 + w].copy_from_slice(s);
        }
    }
}

/// Halves a `width × height` plane by averaging 2 × 2 blocks (odd edges repeat).
pub fn half(plane: &[f32], width: usize, height: usize) -> (Vec<f32>, usize, usize) {
    let (w, h) = (width.div_ceil(2), height.div_ceil(2));
    let at = |x: usize, y: usize| plane[y.min(height - 1) * width + x.min(width - 1)];
    let mut out = Vec::with_capacity(w * h);
    for y in 0..h {
        for x in 0..w {
            out.push(
                0.25 * (at(2 * x, 2 * y) + at(2 * x + 1, 2 * y) + at(2 * x, 2 * y + 1) + at(2 * x + 1, 2 * y + 1)),
            );
        }
    }
    (out, w, h)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brute(plane: &[f32], w: usize, h: usize, r: isize) -> Vec<f32> {
        let at =
            |x: isize, y: isize| plane[y.clamp(0, h as isize - 1) as usize * w + x.clamp(0, w as isize - 1) as usize];
        let mut tmp = vec![0.0; w * h];
        for y in 0..h as isize {
            for x in 0..w as isize {
                tmp[y as usize * w + x as usize] = (-r..=r).map(|d| at(x + d, y)).sum::<f32>() / (2 * r + 1) as f32;
            }
        }
        let at2 =
            |x: isize, y: isize| tmp[y.clamp(0, h as isize - 1) as usize * w + x.clamp(0, w as isize - 1) as usize];
        let mut out = vec![0.0; w * h];
        for y in 0..h as isize {
            for x in 0..w as isize {
                out[y as usize * w + x as usize] = (-r..=r).map(|d| at2(x, y + d)).sum::<f32>() / (2 * r + 1) as f32;
            }
        }
        out
    }

    #[test]
    fn one_pass_equals_the_brute_force_box_with_repeated_edges() {
        let (w, h) = (300, 7);
        let mut rng = ptm_core::synthetic::SeededRng::new(5);
        let plane: Vec<f32> = (0..w * h).map(|_| rng.unit() * 255.0).collect();
        let mut fast = plane.clone();
        box_blur(&mut fast, w, h, 2, 1);
        for (a, b) in fast.iter().zip(brute(&plane, w, h, 2)) {
            assert!((a - b).abs() < 1e-3, "{a} vs {b}");
        }
    }

    #[test]
    fn blur_keeps_constants_and_half_averages() {
        let mut p = vec![3.0f32; 20];
        box_blur(&mut p, 5, 4, 3, 4);
        assert!(p.iter().all(|v| (v - 3.0).abs() < 1e-5));
        let (h, w2, h2) = half(&[0.0, 4.0, 8.0, 12.0], 2, 2);
        assert_eq!((h, w2, h2), (vec![6.0], 1, 1));
    }
}
