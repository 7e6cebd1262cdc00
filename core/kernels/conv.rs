//! A channels-last 2-D convolution as im2col and one matmul, forward and backward, for the
//! conv stem on the CPU.
//!
//! burn-flex 0.22's conv2d spends most of a training step of the cpu config: its forward
//! takes 136 ms for the stem's first layer (3 -> 16 channels, 5 x 5 / 2, 320 frames of
//! 64 x 64, 0.79 GFLOP, on 2 cores), and its backward is burn's generic one (a conv with the
//! output gradient as kernel for the weights, a transposed conv for the input). Here each
//! output pixel's receptive field is gathered once into a row (channels-last, so each kernel
//! row is one contiguous copy), and the layer is `cols [pixels, k*k*c] @ weight [k*k*c, out]`;
//! the backward is `cols^T @ grad` for the weight, a column sum for the bias and, only when
//! the input needs it, `grad @ weight^T` scattered back (col2im). It is a backend extension of
//! burn (`#[backend_extension]`) with its own `Backward`, on Flex and Autodiff<Flex>; other
//! devices use burn's conv2d.

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::ops::FloatTensorOps;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, Backend, Dispatch, Flex, backend_extension};
use burn::nn::conv::Conv2d;
use burn::tensor::{Device, Tensor, TensorData};
use rayon::prelude::*;
use std::sync::Arc;

/// The convolution's shape: square kernel, equal stride and zero padding on every side.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Geometry {
    pub frames: usize,
    pub height: usize,
    pub width: usize,
    pub channels: usize,
    pub kernel: usize,
    pub stride: usize,
    pub padding: usize,
}

impl Geometry {
    pub fn out_height(&self) -> usize {
        (self.height + 2 * self.padding - self.kernel) / self.stride + 1
    }

    pub fn out_width(&self) -> usize {
        (self.width + 2 * self.padding - self.kernel) / self.stride + 1
    }

    /// Output pixels of one frame.
    fn pixels(&self) -> usize {
        self.out_height() * self.out_width()
    }

    /// Length of a receptive field's row: kernel rows, kernel columns, channels.
    fn row(&self) -> usize {
        self.kernel * self.kernel * self.channels
    }

    /// Each kernel row (ky) of output pixel (oy, ox): where it starts in the frame (pixel
    /// index), where in the receptive field's row, and how many pixels of it are inside.
    fn taps(&self, oy: usize, ox: usize) -> impl Iterator<Item = (usize, usize, usize)> + '_ {
        let (k, s, p) = (
            self.kernel as isize,
            self.stride as isize,
            self.padding as isize,
        );
        let (h, w) = (self.height as isize, self.width as isize);
        let x0 = ox as isize * s - p;
        let first = (-x0).clamp(0, k); // kernel columns left of the frame
        let last = (w - x0).clamp(0, k); // kernel columns up to the right edge
        (0..k).filter_map(move |ky| {
            let iy = oy as isize * s - p + ky;
            (iy >= 0 && iy < h && last > first).then(|| {
                let pixel = (iy * w + x0 + first) as usize;
                let at = ((ky * k + first) as usize) * self.channels;
                (pixel, at, (last - first) as usize)
            })
        })
    }
}

/// The receptive fields of every output pixel, `[frames * pixels, k * k * channels]`, zero
/// where the kernel hangs over the frame's edge.
///
/// # Shapes
/// - x: `frames * height * width * channels` floats, channels-last
pub fn im2col(x: &[f32], g: Geometry) -> Vec<f32> {
    let (row, c) = (g.row(), g.channels);
    let frame_in = g.height * g.width * c;
    let mut cols = vec![0.0f32; g.frames * g.pixels() * row];
    cols.par_chunks_mut(g.pixels() * row)
        .enumerate()
        .for_each(|(f, out)| {
            let frame = &x[f * frame_in..(f + 1) * frame_in];
            for oy in 0..g.out_height() {
                for ox in 0..g.out_width() {
                    let dst = &mut out[(oy * g.out_width() + ox) * row..][..row];
                    for (pixel, at, len) in g.taps(oy, ox) {
                        dst[at..at + len * c].copy_from_slice(&frame[pixel * c..][..len * c]);
                    }
                }
            }
        });
    cols
}

/// The adjoint of [`im2col`]: each receptive field's row added back onto the pixels it
/// came from, `frames * height * width * channels` floats.
pub fn col2im(cols: &[f32], g: Geometry) -> Vec<f32> {
    let (row, c) = (g.row(), g.channels);
    let frame_in = g.height * g.width * c;
    let mut x = vec![0.0f32; g.frames * frame_in];
    x.par_chunks_mut(frame_in)
        .enumerate()
        .for_each(|(f, frame)| {
            let rows = &cols[f * g.pixels() * row..][..g.pixels() * row];
            for oy in 0..g.out_height() {
                for ox in 0..g.out_width() {
                    let src = &rows[(oy * g.out_width() + ox) * row..][..row];
                    for (pixel, at, len) in g.taps(oy, ox) {
                        let dst = &mut frame[pixel * c..][..len * c];
                        for (d, s) in dst.iter_mut().zip(&src[at..at + len * c]) {
                            *d += s;
                        }
                    }
                }
            }
        });
    x
}

/// A convolution's kernel side, stride and padding, and whether a ReLU follows it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConvOp {
    pub kernel: usize,
    pub stride: usize,
    pub padding: usize,
    pub relu: bool,
}

/// The channels-last convolution as a burn backend extension.
#[backend_extension(Autodiff, Flex)]
pub trait ConvBackend: Backend {
    /// `x [frames, height, width, channels]`, `weight [out, channels, k, k]` (burn's
    /// layout), `bias [out]` -> `[frames, oh, ow, out]`, through a ReLU when `relu`.
    fn conv_nhwc(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        conv: ConvOp,
    ) -> FloatTensor<Self>;
}

fn geometry(x: &FloatTensor<Flex>, conv: ConvOp) -> Geometry {
    let shape = x.layout().shape();
    Geometry {
        frames: shape[0],
        height: shape[1],
        width: shape[2],
        channels: shape[3],
        kernel: conv.kernel,
        stride: conv.stride,
        padding: conv.padding,
    }
}

/// The values of a contiguous Flex tensor.
pub(crate) fn contiguous_f32(x: &FloatTensor<Flex>) -> &[f32] {
    let (start, end) = x
        .layout()
        .contiguous_offsets()
        .expect("a contiguous tensor");
    &x.storage::<f32>()[start..end]
}

/// A Flex tensor of `values` shaped `shape`.
pub(crate) fn flex_tensor(values: Vec<f32>, shape: Vec<usize>) -> FloatTensor<Flex> {
    Flex::float_from_data(TensorData::new(values, shape), &Default::default())
}

/// The im2col matrix of `x`.
fn columns(x: &FloatTensor<Flex>, g: Geometry) -> FloatTensor<Flex> {
    let x = x.to_contiguous();
    let cols = im2col(contiguous_f32(&x), g);
    flex_tensor(cols, vec![g.frames * g.pixels(), g.row()])
}

/// Output rows per parallel task of the bias, ReLU and column-sum passes. Fixed, so that
/// the column sums add in the same order whatever the threads.
const ROWS: usize = 1024;

/// `cols @ weight + bias`, through a ReLU when `relu`, shaped `[frames, oh, ow, out]`: the
/// bias and the ReLU are one parallel pass over the matmul's output.
fn from_columns(
    cols: FloatTensor<Flex>,
    weight: FloatTensor<Flex>,
    bias: FloatTensor<Flex>,
    g: Geometry,
    relu: bool,
) -> FloatTensor<Flex> {
    let out = weight.layout().shape()[1];
    let mut y = Flex::float_matmul(cols, weight).to_contiguous();
    let bias = bias.to_contiguous();
    let b = contiguous_f32(&bias);
    y.storage_mut::<f32>()
        .par_chunks_mut(ROWS * out)
        .for_each(|rows| {
            for row in rows.chunks_exact_mut(out) {
                for (v, b) in row.iter_mut().zip(b) {
                    *v = if relu { (*v + b).max(0.0) } else { *v + b };
                }
            }
        });
    Flex::float_reshape(y, [g.frames, g.out_height(), g.out_width(), out].into())
}

/// The gradient before the ReLU (zero where its output `y` is zero) when there is one,
/// `[rows, out]`, and its column sums (the bias's gradient), in one parallel pass.
fn masked_grad(
    grad: FloatTensor<Flex>,
    y: Option<&FloatTensor<Flex>>,
    out: usize,
) -> (FloatTensor<Flex>, Vec<f32>) {
    let mut grad = grad.to_contiguous();
    let y = y.map(|y| y.to_contiguous());
    let y = y.as_ref().map(contiguous_f32);
    let sums: Vec<Vec<f32>> = grad
        .storage_mut::<f32>()
        .par_chunks_mut(ROWS * out)
        .enumerate()
        .map(|(i, rows)| {
            let mut sum = vec![0.0f32; out];
            let kept = y.map(|y| &y[i * ROWS * out..][..rows.len()]);
            for (r, row) in rows.chunks_exact_mut(out).enumerate() {
                if let Some(kept) = kept {
                    for (v, y) in row.iter_mut().zip(&kept[r * out..]) {
                        if *y <= 0.0 {
                            *v = 0.0;
                        }
                    }
                }
                for (s, v) in sum.iter_mut().zip(row.iter()) {
                    *s += v;
                }
            }
            sum
        })
        .collect();
    (grad, add_in_order(&sums, out))
}

/// The element-wise sum of the parallel tasks' partial column sums, in task order, so that
/// it is the same whatever the threads.
pub(crate) fn add_in_order(parts: &[Vec<f32>], n: usize) -> Vec<f32> {
    let mut total = vec![0.0f32; n];
    for part in parts {
        for (t, s) in total.iter_mut().zip(part) {
            *t += s;
        }
    }
    total
}

/// burn's weight `[out, channels, k, k]` as the im2col matrix's `[k * k * channels, out]`
/// (rows in kernel-row, kernel-column, channel order). Each row is written whole, reading
/// one tap of every filter, so the copy stays in L1; burn's permute and reshape went through
/// its strided iterator (a quarter of a policy step's time).
pub fn weight_rows(w: &[f32], out: usize, channels: usize, k: usize) -> Vec<f32> {
    let taps = k * k;
    let mut rows = vec![0.0f32; w.len()];
    for c in 0..channels {
        for tap in 0..taps {
            let row = &mut rows[(tap * channels + c) * out..][..out];
            for (o, v) in row.iter_mut().enumerate() {
                *v = w[(o * channels + c) * taps + tap];
            }
        }
    }
    rows
}

/// The inverse of [`weight_rows`]: `[k * k * channels, out]` back to `[out, channels, k, k]`.
pub fn weight_from_rows(rows: &[f32], out: usize, channels: usize, k: usize) -> Vec<f32> {
    let mut w = vec![0.0f32; rows.len()];
    for (o, filter) in w.chunks_exact_mut(channels * k * k).enumerate() {
        for (c, plane) in filter.chunks_exact_mut(k * k).enumerate() {
            for (tap, v) in plane.iter_mut().enumerate() {
                *v = rows[(tap * channels + c) * out + o];
            }
        }
    }
    w
}

/// Weights this thread has laid out as rows lately, with their rows: a policy step or an
/// evaluation reuses them instead of copying each conv's weight again.
const CACHED_WEIGHTS: usize = 6;

thread_local! {
    static WEIGHT_ROWS: std::cell::RefCell<Vec<(FloatTensor<Flex>, FloatTensor<Flex>)>> =
        const { std::cell::RefCell::new(Vec::new()) };
}

/// The im2col matrix's weight, `[k * k * channels, out]`, of burn's `[out, channels, k, k]`.
/// A weight is recognised by its buffer, which the cache's clone keeps alive and shared, so
/// the buffer can neither be freed and reused nor changed in place while it is cached.
fn rows_of(weight: &FloatTensor<Flex>) -> FloatTensor<Flex> {
    let same = |w: &FloatTensor<Flex>| {
        Arc::ptr_eq(&w.data_arc(), &weight.data_arc()) && w.layout() == weight.layout()
    };
    if let Some(rows) =
        WEIGHT_ROWS.with_borrow(|c| c.iter().find(|(w, _)| same(w)).map(|(_, r)| r.clone()))
    {
        return rows;
    }
    let shape = weight.layout().shape().to_vec();
    let (out, channels, k) = (shape[0], shape[1], shape[2]);
    let w = weight.to_contiguous();
    let rows = flex_tensor(
        weight_rows(contiguous_f32(&w), out, channels, k),
        vec![k * k * channels, out],
    );
    WEIGHT_ROWS.with_borrow_mut(|c| {
        if c.len() == CACHED_WEIGHTS {
            c.remove(0);
        }
        c.push((weight.clone(), rows.clone()));
    });
    rows
}

impl ConvBackend for Flex {
    fn conv_nhwc(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        conv: ConvOp,
    ) -> FloatTensor<Self> {
        let g = geometry(&x, conv);
        from_columns(columns(&x, g), rows_of(&weight), bias, g, conv.relu)
    }
}

/// The backward of [`ConvBackend::conv_nhwc`] on Flex: parents x, weight, bias.
#[derive(Debug)]
struct ConvNhwcBackward;

impl Backward<Flex, 3> for ConvNhwcBackward {
    /// The im2col matrix, the weight as its rows, the geometry, and the output when a ReLU
    /// made it.
    type State = (
        FloatTensor<Flex>,
        FloatTensor<Flex>,
        Geometry,
        Option<FloatTensor<Flex>>,
    );

    fn backward(
        self,
        ops: Ops<Self::State, 3>,
        grads: &mut Gradients,
        _checkpointer: &mut Checkpointer,
    ) {
        let [node_x, node_weight, node_bias] = ops.parents;
        let grad = grads.consume::<Flex>(&ops.node);
        let (cols, weight, g, relu_out) = ops.state;
        let out = weight.layout().shape()[1];
        let (grad, d_bias) = masked_grad(grad, relu_out.as_ref(), out);
        let grad = Flex::float_reshape(grad, [g.frames * g.pixels(), out].into());
        if let Some(node) = node_weight {
            let d_rows =
                Flex::float_matmul(Flex::float_transpose(cols), grad.clone()).to_contiguous();
            let d_weight = weight_from_rows(contiguous_f32(&d_rows), out, g.channels, g.kernel);
            let shape = vec![out, g.channels, g.kernel, g.kernel];
            grads.register::<Flex>(node.id, flex_tensor(d_weight, shape));
        }
        if let Some(node) = node_bias {
            grads.register::<Flex>(node.id, flex_tensor(d_bias, vec![out]));
        }
        if let Some(node) = node_x {
            let d_cols = Flex::float_matmul(grad, Flex::float_transpose(weight)).to_contiguous();
            let d_x = col2im(contiguous_f32(&d_cols), g);
            let shape = vec![g.frames, g.height, g.width, g.channels];
            grads.register::<Flex>(node.id, flex_tensor(d_x, shape));
        }
    }
}

impl<C: CheckpointStrategy> ConvBackend for Autodiff<Flex, C> {
    fn conv_nhwc(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        conv: ConvOp,
    ) -> FloatTensor<Self> {
        let prepared = ConvNhwcBackward
            .prepare::<C>([x.node(), weight.node(), bias.node()])
            .compute_bound()
            .stateful();
        match prepared {
            OpsKind::Tracked(prep) => {
                let g = geometry(x.primitive(), conv);
                let cols = columns(x.primitive(), g);
                let (w, b) = (rows_of(weight.primitive()), bias.primitive().clone());
                let y = from_columns(cols.clone(), w.clone(), b, g, conv.relu);
                let relu_out = conv.relu.then(|| y.clone());
                prep.finish((cols, w, g, relu_out), y)
            }
            OpsKind::UnTracked(prep) => prep.finish(Flex::conv_nhwc(
                x.into_primitive(),
                weight.into_primitive(),
                bias.into_primitive(),
                conv,
            )),
        }
    }
}

thread_local! {
    static PLAIN_BURN: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Runs `work` with burn's own conv2d and layer norm in place of the extensions on this
/// thread: the plain burn version of the model, which the exactness tests compare the
/// optimised one with.
pub fn with_plain_burn<T>(work: impl FnOnce() -> T) -> T {
    let before = PLAIN_BURN.replace(true);
    let out = work();
    PLAIN_BURN.set(before);
    out
}

/// Whether the tensor extension runs on `device` (Flex, with or without autodiff).
pub(crate) fn on_flex(device: &Device) -> bool {
    !PLAIN_BURN.get() && device.clone().without_autodiff() == Device::flex()
}

/// `conv` applied to channels-last frames `[frames, height, width, channels]`, giving
/// `[frames, oh, ow, out]`, through a ReLU when `relu`: through [`ConvBackend::conv_nhwc`] on
/// Flex, through burn's conv2d (and relu) elsewhere. The kernel must be square with equal
/// strides and symmetric explicit padding.
pub fn conv2d_nhwc(conv: &Conv2d, x: Tensor<4>, padding: usize, relu: bool) -> Tensor<4> {
    let [out, _, kh, kw] = conv.weight.dims();
    assert!(
        kh == kw && conv.stride[0] == conv.stride[1] && conv.groups == 1,
        "conv2d_nhwc needs a square, ungrouped kernel"
    );
    let bias = match &conv.bias {
        Some(b) => b.val(),
        None => Tensor::zeros([out], &x.device()),
    };
    if !on_flex(&x.device()) {
        let y = conv.forward(x.permute([0, 3, 1, 2])).permute([0, 2, 3, 1]);
        return if relu {
            burn::tensor::activation::relu(y)
        } else {
            y
        };
    }
    Tensor::from_dispatch(<Dispatch as ConvBackend>::conv_nhwc(
        x.into_dispatch(),
        conv.weight.val().into_dispatch(),
        bias.into_dispatch(),
        ConvOp {
            kernel: kh,
            stride: conv.stride[0],
            padding,
            relu,
        },
    ))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use burn::nn::PaddingConfig2d;
    use burn::nn::conv::Conv2dConfig;
    use burn::tensor::Distribution;

    /// The largest |a - b| relative to the largest |b|.
    pub(crate) fn relative_error<const D: usize>(a: Tensor<D>, b: Tensor<D>) -> f32 {
        let (a, b) = (
            a.try_into_vec_as::<f32>().unwrap(),
            b.try_into_vec_as::<f32>().unwrap(),
        );
        let scale = b.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        let worst = a
            .iter()
            .zip(&b)
            .fold(0.0f32, |m, (x, y)| m.max((x - y).abs()));
        worst / scale
    }

    /// Forward and every gradient against burn's conv2d (and relu), for the stem's three
    /// shapes and one with stride 1 and a kernel wider than the padding allows; with 70
    /// frames the bias, ReLU and column-sum passes split into several tasks.
    #[test]
    fn conv_nhwc_matches_burns_conv2d_forward_and_backward() {
        let device = Device::flex().autodiff();
        let shapes = [
            (3, 16, 5, 2, 2, 16),
            (16, 32, 3, 2, 1, 8),
            (32, 128, 3, 2, 1, 4),
            (4, 5, 3, 1, 0, 7),
        ];
        for ((c, out, k, s, p, side), relu) in shapes
            .into_iter()
            .flat_map(|shape| [(shape, false), (shape, true)])
        {
            let conv = Conv2dConfig::new([c, out], [k, k])
                .with_stride([s, s])
                .with_padding(PaddingConfig2d::Explicit(p, p, p, p))
                .init(&device);
            let x =
                Tensor::<4>::random([70, side, side, c], Distribution::Normal(0.0, 1.0), &device)
                    .require_grad();
            let mut reference = conv
                .forward(x.clone().permute([0, 3, 1, 2]))
                .permute([0, 2, 3, 1]);
            if relu {
                reference = burn::tensor::activation::relu(reference);
            }
            let ours = conv2d_nhwc(&conv, x.clone(), p, relu);
            assert_eq!(ours.dims(), reference.dims());
            // A loss that weighs every output differently, so each gradient is exercised.
            let weights = Tensor::<4>::random(ours.dims(), Distribution::Normal(0.0, 1.0), &device);
            let grads_ours = (ours.clone() * weights.clone()).sum().backward();
            let grads_ref = (reference.clone() * weights).sum().backward();
            let e = relative_error(ours.clone(), reference.clone());
            assert!(e < 1e-5, "forward of {c}->{out} k{k} relu {relu}: {e}");
            let pairs = [
                (x.grad(&grads_ours).unwrap(), x.grad(&grads_ref).unwrap()),
                (
                    conv.weight.grad(&grads_ours).unwrap(),
                    conv.weight.grad(&grads_ref).unwrap(),
                ),
            ];
            for (i, (a, b)) in pairs.into_iter().enumerate() {
                let e = relative_error(a, b);
                assert!(e < 1e-4, "gradient {i} of {c}->{out} k{k} relu {relu}: {e}");
            }
            let bias = conv.bias.as_ref().unwrap();
            let (a, b) = (
                bias.grad(&grads_ours).unwrap(),
                bias.grad(&grads_ref).unwrap(),
            );
            let e = relative_error(a.reshape([1, 1, 1, out]), b.reshape([1, 1, 1, out]));
            assert!(
                e < 1e-4,
                "bias gradient of {c}->{out} k{k} relu {relu}: {e}"
            );
        }
    }

    /// The cache of weight rows: a conv whose weight is replaced, one after another with the
    /// same shape and the old one dropped, follows each new weight.
    #[test]
    fn a_replaced_weight_is_never_served_from_the_cache() {
        let device = Device::flex();
        let mut conv = Conv2dConfig::new([4, 6], [3, 3])
            .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1))
            .init(&device);
        let x = Tensor::<4>::random([2, 5, 5, 4], Distribution::Normal(0.0, 1.0), &device);
        for round in 0..10 {
            let reference = conv
                .forward(x.clone().permute([0, 3, 1, 2]))
                .permute([0, 2, 3, 1]);
            let ours = conv2d_nhwc(&conv, x.clone(), 1, false);
            assert!(
                relative_error(ours.clone(), reference) < 1e-5,
                "round {round}"
            );
            let again = conv2d_nhwc(&conv, x.clone(), 1, false);
            assert_eq!(again.into_data(), ours.into_data(), "round {round}: cached");
            let fresh = Tensor::<4>::random([6, 4, 3, 3], Distribution::Normal(0.0, 1.0), &device);
            conv.weight = burn::module::Param::from_tensor(fresh);
        }
    }

    #[test]
    fn weight_rows_are_burns_permute_and_reshape_and_invert() {
        let (out, c, k) = (5, 3, 3);
        let w = Tensor::<4>::random(
            [out, c, k, k],
            Distribution::Normal(0.0, 1.0),
            &Device::flex(),
        );
        let values = w.clone().into_data().try_to_vec::<f32>().unwrap();
        let burn = w.permute([2, 3, 1, 0]).reshape([k * k * c, out]);
        let rows = weight_rows(&values, out, c, k);
        assert_eq!(rows, burn.into_data().try_to_vec::<f32>().unwrap());
        assert_eq!(weight_from_rows(&rows, out, c, k), values);
    }

    #[test]
    fn col2im_is_the_adjoint_of_im2col() {
        // <im2col(x), y> = <x, col2im(y)> for any x, y.
        let g = Geometry {
            frames: 2,
            height: 7,
            width: 6,
            channels: 3,
            kernel: 3,
            stride: 2,
            padding: 1,
        };
        let x: Vec<f32> = (0..2 * 7 * 6 * 3)
            .map(|i| ((i * 37) % 11) as f32 - 5.0)
            .collect();
        let cols = im2col(&x, g);
        let y: Vec<f32> = (0..cols.len())
            .map(|i| ((i * 13) % 7) as f32 - 3.0)
            .collect();
        let lhs: f32 = cols.iter().zip(&y).map(|(a, b)| a * b).sum();
        let rhs: f32 = x.iter().zip(col2im(&y, g)).map(|(a, b)| a * b).sum();
        assert_eq!(lhs, rhs);
        assert_eq!(cols.len(), 2 * 4 * 3 * 27, "4 x 3 output pixels per frame");
    }
}
