use super::*;

/// `DynamicQuantizeLinear` + `ConvInteger` + scales + bias as the ONNX operators define them,
/// in plain loops over the NCHW input: what the fused op must give, bit for bit.
fn reference(g: &Geometry, input: &[f32], weights: &[u8], wz: u8, ws: f32, bias: &[f32]) -> Vec<f32> {
    let (scale, zero) = quantisation(input);
    let [oh, ow] = g.output().unwrap();
    let [kh, kw] = g.kernel;
    let c_out = bias.len();
    let mut out = vec![0f32; c_out * oh * ow];
    for co in 0..c_out {
        for oy in 0..oh {
            for ox in 0..ow {
                let mut acc = 0i32;
                for c in 0..g.c_in {
                    for ky in 0..kh {
                        for kx in 0..kw {
                            let (y, x) = (
                                (oy * g.strides[0] + ky) as isize - g.pads[0] as isize,
                                (ox * g.strides[1] + kx) as isize - g.pads[1] as isize,
                            );
                            let inside = (0..g.h as isize).contains(&y) && (0..g.w as isize).contains(&x);
                            let q = if inside {
                                quantise(input[(c * g.h + y as usize) * g.w + x as usize], scale, zero)
                            } else {
                                zero
                            };
                            let w = weights[((co * g.c_in + c) * kh + ky) * kw + kx];
                            acc += (i32::from(q) - i32::from(zero)) * (i32::from(w) - i32::from(wz));
                        }
                    }
                }
                out[(co * oh + oy) * ow + ox] = acc as f32 * (scale * ws) + bias[co];
            }
        }
    }
    out
}

/// Weights drawn from `weights`' range with their zero point `wz`.
fn case(g: Geometry, c_out: usize, kernel: Kernel, weights: (std::ops::Range<usize>, u8)) {
    let mut rng = crate::rng::SplitMix64::new(11);
    let input: Vec<f32> = (0..g.c_in * g.h * g.w)
        .map(|_| rng.below(2001) as f32 / 1000.0 - 0.7)
        .collect();
    let [kh, kw] = g.kernel;
    let (range, wz) = weights;
    let weights: Vec<u8> = (0..c_out * g.c_in * kh * kw)
        .map(|_| (range.start + rng.below(range.end - range.start)) as u8)
        .collect();
    let bias: Vec<f32> = (0..c_out).map(|i| i as f32 * 0.01 - 0.2).collect();
    let ws = 0.0123;
    let op = QuantConv::new(g.clone(), &weights, wz, ws, &bias, kernel).unwrap();
    let [oh, ow] = g.output().unwrap();
    let mut got = vec![0f32; c_out * oh * ow];
    op.convolve(&input, &mut got).unwrap();
    assert_eq!(
        got,
        reference(&g, &input, &weights, wz, ws, &bias),
        "{g:?} on {kernel:?}"
    );
}

fn geometry(c_in: usize, h: usize, w: usize, k: usize, s: usize, p: usize) -> Geometry {
    Geometry {
        c_in,
        h,
        w,
        kernel: [k, k],
        strides: [s, s],
        pads: [p, p + 1, p, p],
    }
}

/// Stride 1 over whole chunks (rows read in place), stride 2 and a 1 × 1 (patches gathered from
/// planes of four channels), channels that are not whole chunks, and channels that are not
/// whole groups of four (an NCHW image, patches gathered byte by byte), each on every kernel
/// this CPU has, with full-range
/// weights, 7-bit ones (`reduce_range`) and ones of which one value in 130 lies out of the
/// narrow kernel's reach (AVX2's narrow kernel for the last two).
#[test]
fn fused_convolutions_give_the_operators_values() {
    for weights in [(0..256, 131), (0..128, 61), (60..190, 122)] {
        for kernel in Kernel::here() {
            case(geometry(64, 9, 7, 3, 1, 1), 32, kernel, weights.clone());
            case(geometry(64, 9, 8, 3, 2, 1), 64, kernel, weights.clone());
            case(geometry(128, 6, 5, 1, 2, 0), 32, kernel, weights.clone());
            case(geometry(24, 5, 6, 3, 1, 1), 32, kernel, weights.clone());
            case(geometry(6, 5, 6, 3, 2, 1), 32, kernel, weights.clone());
            case(geometry(64, 4, 4, 3, 1, 0), 48, kernel, weights.clone());
            case(geometry(64, 4, 4, 3, 1, 0), 30, kernel, weights.clone());
        }
    }
}

#[test]
fn shapes_that_disagree_are_refused() {
    let g = geometry(64, 4, 4, 3, 1, 1);
    let bias = [0.0f32; 32];
    assert!(QuantConv::new(g.clone(), &[0; 32 * 64 * 9], 0, 1.0, &bias, Kernel::Portable).is_some());
    assert!(QuantConv::new(g.clone(), &[0; 32 * 64 * 8], 0, 1.0, &bias, Kernel::Portable).is_none());
    assert!(QuantConv::new(g.clone(), &[0; 32 * 64 * 9], 0, f32::NAN, &bias, Kernel::Portable).is_none());
    let too_small = Geometry {
        h: 1,
        w: 1,
        pads: [0; 4],
        ..g
    };
    assert!(QuantConv::new(too_small, &[0; 32 * 64 * 9], 0, 1.0, &bias, Kernel::Portable).is_none());
}

/// On a pool of two (the gaze network's when the probe says it pays), the halves side by side —
/// of the image's fill, the gathered patches and the product — give the same values, channel
/// and group counts that split unevenly included.
#[test]
fn the_product_split_over_a_pool_gives_the_same_values() {
    use tract_linalg::multithread::{multithread_tract_scope, Executor};
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    multithread_tract_scope(Executor::MultiThread(Arc::new(pool)), || {
        for kernel in Kernel::here() {
            case(geometry(64, 9, 7, 3, 1, 1), 32, kernel, (60..190, 122));
            case(geometry(64, 4, 4, 3, 1, 0), 48, kernel, (0..256, 131));
            case(geometry(24, 5, 6, 3, 1, 1), 36, kernel, (0..128, 61));
            case(geometry(20, 9, 8, 3, 2, 1), 36, kernel, (60..190, 122));
            case(geometry(128, 6, 5, 1, 2, 0), 32, kernel, (0..256, 131));
            case(geometry(6, 5, 6, 3, 2, 1), 32, kernel, (0..256, 131));
        }
    });
}
