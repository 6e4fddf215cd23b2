//! Bilinear samples of an RGB image, sixteen at a time on AVX-512 (four gathers of the
//! neighbours' bytes instead of twelve loads a sample), eight at a time on AVX2: the ETH-XGaze crop's 50 000 samples
//! took 1.2 ms a frame one by one, on the estimating worker (docs/PERFORMANCE.md). The lanes
//! compute what [`RgbImage::sample_tap`] does, operation for operation, so the values are the
//! same to the bit.

use super::RgbImage;

/// Samples one call takes.
pub const LANES: usize = 16;

/// Where one sample's four neighbours lie (byte offsets of the top-left one and of the steps
/// right and down, 0 on the last column or row) and how much the right and lower ones weigh.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tap {
    pub index: u32,
    pub right: u32,
    pub down: u32,
    pub fx: f32,
    pub fy: f32,
}

impl RgbImage {
    /// The neighbours of (x, y); `None` outside the image (or NaN).
    #[inline(always)]
    pub fn tap(&self, x: f64, y: f64) -> Option<Tap> {
        if !(x >= 0.0 && y >= 0.0 && x <= (self.width - 1) as f64 && y <= (self.height - 1) as f64) {
            return None;
        }
        // Truncation is the floor here (both are ≥ 0) without a libm call: this runs for every
        // tensor pixel of every crop.
        let (x0, y0) = (x as usize, y as usize);
        let width = self.width as usize;
        Some(Tap {
            index: ((y0 * width + x0) * 3) as u32,
            right: if x0 + 1 < width { 3 } else { 0 },
            down: if y0 + 1 < self.height as usize {
                (width * 3) as u32
            } else {
                0
            },
            fx: (x - x0 as f64) as f32,
            fy: (y - y0 as f64) as f32,
        })
    }

    /// The bilinear value at `tap`, channel by channel.
    #[inline(always)]
    pub fn sample_tap(&self, tap: &Tap) -> [f32; 3] {
        let (i, dx, dy) = (tap.index as usize, tap.right as usize, tap.down as usize);
        let (fx, fy) = (tap.fx, tap.fy);
        // One bounds check for the four neighbours.
        let quad = &self.data[i..i + dy + dx + 3];
        let mut out = [0.0f32; 3];
        for (k, v) in out.iter_mut().enumerate() {
            let (a, b) = (quad[k] as f32, quad[dx + k] as f32);
            let (c, d) = (quad[dy + k] as f32, quad[dy + dx + k] as f32);
            let top = a * (1.0 - fx) + b * fx;
            let bottom = c * (1.0 - fx) + d * fx;
            *v = top * (1.0 - fy) + bottom * fy;
        }
        out
    }

    /// `taps[j]`'s value (0 where `None`) into `out[k][j]` for each channel `k`: sixteen lanes
    /// at once where the CPU has AVX-512.
    pub fn sample_lanes(&self, taps: &[Option<Tap>; LANES], out: &mut [[f32; LANES]; 3]) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx512f") && self.gathers_fit(taps) {
            // Safety: the CPU has AVX-512F, and every lane's four-byte reads lie inside the data.
            unsafe { lanes::sample(self, taps, out) };
            return;
        }
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && self.gathers_fit(taps) {
            // Safety: the CPU has AVX2, and every lane's four-byte reads lie inside the data.
            unsafe { lanes::sample_avx2(self, taps, out) };
            return;
        }
        for (j, tap) in taps.iter().enumerate() {
            let rgb = tap.map_or([0.0; 3], |t| self.sample_tap(&t));
            for k in 0..3 {
                out[k][j] = rgb[k];
            }
        }
    }

    /// Whether each tap's four neighbours can be read as four bytes each (one past the pixel's
    /// three) inside the data, at offsets a gather's `i32` holds.
    #[cfg(target_arch = "x86_64")]
    fn gathers_fit(&self, taps: &[Option<Tap>; LANES]) -> bool {
        self.data.len() < i32::MAX as usize
            && taps
                .iter()
                .flatten()
                .all(|t| (t.index + t.right + t.down) as usize + 4 <= self.data.len())
    }
}

#[cfg(target_arch = "x86_64")]
mod lanes {
    use crate::image::{
        bilinear::{Tap, LANES},
        RgbImage,
    };
    use std::arch::x86_64::*;

    /// # Safety
    /// AVX-512F must be available, and `image.gathers_fit(taps)`.
    #[target_feature(enable = "avx512f")]
    pub unsafe fn sample(image: &RgbImage, taps: &[Option<Tap>; LANES], out: &mut [[f32; LANES]; 3]) {
        let (mut index, mut right, mut down) = ([0i32; LANES], [0i32; LANES], [0i32; LANES]);
        let (mut fx, mut fy) = ([0f32; LANES], [0f32; LANES]);
        let mut inside = 0u16;
        for (j, tap) in taps.iter().enumerate() {
            if let Some(t) = tap {
                (index[j], right[j], down[j]) = (t.index as i32, t.right as i32, t.down as i32);
                (fx[j], fy[j]) = (t.fx, t.fy);
                inside |= 1 << j;
            }
        }
        let base = image.data.as_ptr();
        // Safety (all below): plain vector arithmetic on locals; the gathers read four bytes
        // at each inside lane's neighbour, inside the data (the caller's promise).
        unsafe {
            let load_i = |v: &[i32; LANES]| _mm512_loadu_si512(v.as_ptr().cast());
            let (i, dx, dy) = (load_i(&index), load_i(&right), load_i(&down));
            let gather = |offsets: __m512i| {
                _mm512_mask_i32gather_epi32::<1>(_mm512_setzero_si512(), inside, offsets, base.cast())
            };
            let a = gather(i);
            let b = gather(_mm512_add_epi32(i, dx));
            let c = gather(_mm512_add_epi32(i, dy));
            let d = gather(_mm512_add_epi32(_mm512_add_epi32(i, dy), dx));
            let fx = _mm512_loadu_ps(fx.as_ptr());
            let fy = _mm512_loadu_ps(fy.as_ptr());
            let one = _mm512_set1_ps(1.0);
            let (gx, gy) = (_mm512_sub_ps(one, fx), _mm512_sub_ps(one, fy));
            let byte = _mm512_set1_epi32(0xFF);
            for (k, row) in out.iter_mut().enumerate() {
                let channel = |v: __m512i| {
                    let shifted = _mm512_srlv_epi32(v, _mm512_set1_epi32(8 * k as i32));
                    _mm512_cvtepi32_ps(_mm512_and_si512(shifted, byte))
                };
                let top = _mm512_add_ps(_mm512_mul_ps(channel(a), gx), _mm512_mul_ps(channel(b), fx));
                let bottom = _mm512_add_ps(_mm512_mul_ps(channel(c), gx), _mm512_mul_ps(channel(d), fx));
                let value = _mm512_add_ps(_mm512_mul_ps(top, gy), _mm512_mul_ps(bottom, fy));
                // Outside lanes are 0, as one by one.
                _mm512_storeu_ps(row.as_mut_ptr(), _mm512_maskz_mov_ps(inside, value));
            }
        }
    }

    /// The same in two halves of eight lanes (AVX2's gathers), for x86-64 without AVX-512.
    ///
    /// # Safety
    /// AVX2 must be available, and `image.gathers_fit(taps)`.
    #[target_feature(enable = "avx2")]
    pub unsafe fn sample_avx2(image: &RgbImage, taps: &[Option<Tap>; LANES], out: &mut [[f32; LANES]; 3]) {
        const HALF: usize = LANES / 2;
        let (mut index, mut right, mut down) = ([0i32; LANES], [0i32; LANES], [0i32; LANES]);
        let (mut fx, mut fy) = ([0f32; LANES], [0f32; LANES]);
        let mut inside = [0i32; LANES];
        for (j, tap) in taps.iter().enumerate() {
            if let Some(t) = tap {
                (index[j], right[j], down[j]) = (t.index as i32, t.right as i32, t.down as i32);
                (fx[j], fy[j]) = (t.fx, t.fy);
                inside[j] = -1;
            }
        }
        let base = image.data.as_ptr();
        let mut values = [[0f32; LANES]; 3];
        // Safety (all below): vector arithmetic on locals (`lddqu` and masked stores: plain
        // loads and stores carry precondition checks in our build); the gathers read four
        // bytes at each inside lane's neighbour, inside the data (the caller's promise).
        unsafe {
            for h in (0..LANES).step_by(HALF) {
                let load_i = |v: &[i32; LANES]| _mm256_lddqu_si256(v[h..].as_ptr().cast());
                let load_f =
                    |v: &[f32; LANES]| _mm256_castsi256_ps(_mm256_lddqu_si256(v[h..].as_ptr().cast()));
                let (i, dx, dy, mask) = (load_i(&index), load_i(&right), load_i(&down), load_i(&inside));
                let gather = |offsets: __m256i| {
                    _mm256_mask_i32gather_epi32::<1>(_mm256_setzero_si256(), base.cast(), offsets, mask)
                };
                let a = gather(i);
                let b = gather(_mm256_add_epi32(i, dx));
                let c = gather(_mm256_add_epi32(i, dy));
                let d = gather(_mm256_add_epi32(_mm256_add_epi32(i, dy), dx));
                let (fx, fy) = (load_f(&fx), load_f(&fy));
                let one = _mm256_set1_ps(1.0);
                let (gx, gy) = (_mm256_sub_ps(one, fx), _mm256_sub_ps(one, fy));
                let byte = _mm256_set1_epi32(0xFF);
                for (k, row) in values.iter_mut().enumerate() {
                    let channel = |v: __m256i| {
                        let shifted = _mm256_srlv_epi32(v, _mm256_set1_epi32(8 * k as i32));
                        _mm256_cvtepi32_ps(_mm256_and_si256(shifted, byte))
                    };
                    let top = _mm256_add_ps(_mm256_mul_ps(channel(a), gx), _mm256_mul_ps(channel(b), fx));
                    let bottom = _mm256_add_ps(_mm256_mul_ps(channel(c), gx), _mm256_mul_ps(channel(d), fx));
                    let value = _mm256_add_ps(_mm256_mul_ps(top, gy), _mm256_mul_ps(bottom, fy));
                    // Outside lanes are 0, as one by one.
                    let value = _mm256_and_ps(value, _mm256_castsi256_ps(mask));
                    _mm256_maskstore_ps(row[h..].as_mut_ptr(), _mm256_set1_epi32(-1), value);
                }
            }
        }
        *out = values;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Random points over a textured image, some outside and some on the last row and column:
    /// the lanes give what one by one gives, to the bit.
    #[test]
    fn the_lanes_give_the_one_by_one_values() {
        let (w, h) = (37u32, 23u32);
        let mut image = RgbImage::new(w, h);
        let mut rng = crate::rng::SplitMix64::new(9);
        for y in 0..h {
            for x in 0..w {
                image.put_pixel(x, y, [0, 1, 2].map(|_| rng.below(256) as u8));
            }
        }
        for round in 0..200 {
            let point = |_| {
                let x = rng.below(4000) as f64 / 100.0 - 1.5;
                let y = rng.below(2500) as f64 / 100.0 - 1.0;
                match round % 3 {
                    0 => (x, y),
                    1 => ((w - 1) as f64, y),
                    _ => (x, (h - 1) as f64),
                }
            };
            let points: [(f64, f64); LANES] = std::array::from_fn(point);
            let taps = points.map(|(x, y)| image.tap(x, y));
            let mut got = [[f32::NAN; LANES]; 3];
            image.sample_lanes(&taps, &mut got);
            let mut runs = vec![("best", got)];
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") && image.gathers_fit(&taps) {
                let mut avx2 = [[f32::NAN; LANES]; 3];
                // Safety: AVX2 is here and the gathers fit (checked).
                unsafe { lanes::sample_avx2(&image, &taps, &mut avx2) };
                runs.push(("avx2", avx2));
            }
            for (kernel, got) in &runs {
                for (j, &(x, y)) in points.iter().enumerate() {
                    let rgb = image.sample_bilinear(x, y).unwrap_or([0.0; 3]);
                    for k in 0..3 {
                        assert_eq!(
                            got[k][j].to_bits(),
                            rgb[k].to_bits(),
                            "{kernel}: ({x}, {y}) channel {k}"
                        );
                    }
                }
            }
        }
    }
}
