use super::*;
use tract_onnx::tract_core::ops::cnn::{Conv, KernelFormat, PaddingSpec, PoolSpec};
use tract_onnx::tract_core::ops::nn::DataFormat;

/// A model of one f32 convolution over `[1, c_in, h, w]` with random weights and bias.
fn conv_model(
    c_in: usize,
    hw: [usize; 2],
    c_out: usize,
    kernel: [usize; 2],
    strides: [usize; 2],
    pads: [usize; 4],
) -> TypedModel {
    let mut rng = crate::rng::SplitMix64::new(11);
    let mut random =
        |n: usize| -> Vec<f32> { (0..n).map(|_| rng.below(2001) as f32 / 1000.0 - 1.0).collect() };
    let weights = Tensor::from_shape(
        &[c_out, c_in, kernel[0], kernel[1]],
        &random(c_out * c_in * kernel[0] * kernel[1]),
    )
    .unwrap();
    let bias = Tensor::from_shape(&[c_out], &random(c_out)).unwrap();
    let mut model = TypedModel::default();
    let input = model
        .add_source("input", f32::fact([1, c_in, hw[0], hw[1]]))
        .unwrap();
    let weights = model.add_const("weights", weights).unwrap();
    let bias = model.add_const("bias", bias).unwrap();
    let conv = Conv {
        pool_spec: PoolSpec {
            data_format: DataFormat::NCHW,
            kernel_shape: tvec!(kernel[0], kernel[1]),
            padding: PaddingSpec::Explicit(tvec!(pads[0], pads[1]), tvec!(pads[2], pads[3])),
            dilations: None,
            strides: Some(tvec!(strides[0], strides[1])),
            input_channels: c_in,
            output_channels: c_out,
        },
        kernel_fmt: KernelFormat::OIHW,
        group: 1,
        q_params: None,
    };
    let out = model.wire_node("conv", conv, &[input, weights, bias]).unwrap();
    model.select_output_outlets(&out).unwrap();
    model
}

/// Values like a normalised image's, every one different.
fn image(shape: [usize; 4]) -> Tensor {
    let mut rng = crate::rng::SplitMix64::new(5);
    let values: Vec<f32> = (0..shape.iter().product::<usize>())
        .map(|_| (rng.below(1 << 20) as f32 / (1 << 19) as f32 - 1.0) * 2.1)
        .collect();
    Tensor::from_shape(&shape, &values).unwrap()
}

#[test]
fn a_split_keeps_sixteen_significant_bits() {
    let mut rng = crate::rng::SplitMix64::new(1);
    for _ in 0..10_000 {
        let x = (rng.below(1 << 30) as f32 / (1 << 20) as f32 - 512.0) * 1.37e-3;
        let (high, low) = amx::split(x);
        let back = f32::from_bits(u32::from(high) << 16) + f32::from_bits(u32::from(low) << 16);
        assert!((back - x).abs() <= x.abs() * 2f32.powi(-16), "{x} → {back}");
    }
    assert_eq!(amx::split(0.0), (0, 0));
    assert_eq!(amx::split(1.0), (0x3F80, 0));
}

/// ETH-XGaze's first convolution (7×7 stride 2 padded by 3, 3 → 64 channels) on a smaller
/// image, a 3×3 one padded by 1 with channels that fill no chunk, stride 1 down, and the face
/// mesh's (padded after only) with three and one channel tiles: the tiles
/// against tract's own f32 convolution, to a 16-bit split's rounding. One bf16 product alone
/// is ~1e-3 of the scale off, and fails this.
#[test]
fn the_tiles_give_tracts_convolution_to_a_hundred_thousandth() {
    let cases = [
        (3, [48, 64], 64, [7, 7], [2, 2], [3, 3, 3, 3]),
        (5, [32, 32], 32, [3, 3], [2, 2], [1, 1, 1, 1]),
        (2, [9, 64], 32, [3, 5], [1, 2], [0, 2, 1, 1]),
        (3, [64, 64], 48, [3, 3], [2, 2], [0, 0, 1, 1]),
        (3, [64, 64], 16, [3, 3], [2, 2], [0, 0, 1, 1]),
    ];
    for (c_in, hw, c_out, kernel, strides, pads) in cases {
        let model = conv_model(c_in, hw, c_out, kernel, strides, pads);
        let mut ours = model.clone();
        let swapped = swap_bf16_convs(&mut ours).unwrap();
        if !crate::infer::cpu::amx_bf16() {
            assert_eq!(swapped, 0, "no AMX-BF16: tract keeps its convolutions");
            continue;
        }
        assert_eq!(swapped, 1, "{kernel:?} {strides:?}");
        let input = image([1, c_in, hw[0], hw[1]]);
        let (shape, expected) = super::super::testing::run(model, &input);
        let (our_shape, got) = super::super::testing::run(ours, &input);
        assert_eq!(shape, our_shape);
        let scale = expected.iter().fold(0f32, |m, v| m.max(v.abs()));
        let worst = expected
            .iter()
            .zip(&got)
            .fold(0f32, |m, (e, g)| m.max((e - g).abs()));
        assert!(
            worst <= 1e-5 * scale,
            "{kernel:?} {strides:?}: {worst} of {scale}"
        );
    }
}

/// Stride 1 across, output rows that are no whole tiles, or channels that fill no whole tile:
/// tract keeps them.
#[test]
fn shapes_the_tiles_do_not_cover_are_left_to_tract() {
    let cases = [
        (3, [32, 32], 32, [3, 3], [2, 1], [1, 1, 1, 1]),
        (3, [32, 40], 32, [3, 3], [2, 2], [1, 1, 1, 1]),
        (3, [32, 32], 24, [3, 3], [2, 2], [1, 1, 1, 1]),
    ];
    for (c_in, hw, c_out, kernel, strides, pads) in cases {
        let mut model = conv_model(c_in, hw, c_out, kernel, strides, pads);
        assert_eq!(
            swap_bf16_convs(&mut model).unwrap(),
            0,
            "{hw:?} {c_out} {strides:?}"
        );
    }
}
