//! GPU tests of the building blocks against CPU truth: prefix sum vs a serial scan, radix sort
//! vs `sort_by_key` (stable), float-atomic sums (native and compare-exchange) vs exact sums.

use rand::{Rng, SeedableRng};

use crate::buffers::{GrowBuffer, Readback};
use crate::context::{ContextOptions, GpuContext};
use crate::kernels::{compose, groups, Kernel, UniformPool};
use crate::scan::Scanner;
use crate::sort::RadixSorter;
use crate::testing::{context_for_test, default_context_for_test};

fn gpu_scan(ctx: &GpuContext, values: &[u32]) -> (Vec<u32>, u32) {
    let mut scanner = Scanner::new(ctx).unwrap();
    let mut uniforms = UniformPool::default();
    let mut data = GrowBuffer::storage(ctx, "scan data", 16);
    data.upload(ctx, values).unwrap();
    let mut encoder = ctx.device.create_command_encoder(&Default::default());
    scanner
        .record(
            ctx,
            &mut encoder,
            &mut uniforms,
            data.buffer(),
            values.len() as u32,
        )
        .unwrap();
    ctx.queue.submit([encoder.finish()]);
    let mut readback = Readback::new(ctx);
    let out = readback
        .read::<u32>(
            ctx,
            &[
                (data.buffer(), values.len()),
                (scanner.total_buffer().unwrap(), 1),
            ],
        )
        .unwrap();
    (out[0].clone(), out[1][0])
}

#[test]
fn prefix_sum_matches_serial_scan_for_many_lengths() {
    let Some(ctx) = default_context_for_test() else {
        return;
    };
    let mut rng = rand::rngs::StdRng::seed_from_u64(7);
    // Lengths around block boundaries and a three-level scan (> 512 * 512).
    for &n in &[0usize, 1, 2, 511, 512, 513, 1000, 262_144, 262_145, 300_001] {
        let values: Vec<u32> = (0..n).map(|_| rng.random_range(0..16)).collect();
        let (scanned, total) = gpu_scan(&ctx, &values);
        let mut running = 0u32;
        let expected: Vec<u32> = values
            .iter()
            .map(|&v| {
                let before = running;
                running += v;
                before
            })
            .collect();
        assert_eq!(scanned, expected, "scan of length {n}");
        assert_eq!(total, running, "total of length {n}");
    }
}

fn gpu_sort(ctx: &GpuContext, keys: &[u32], values: &[u32], key_bits: u32) -> (Vec<u32>, Vec<u32>) {
    let mut scanner = Scanner::new(ctx).unwrap();
    let mut sorter = RadixSorter::new(ctx).unwrap();
    let mut uniforms = UniformPool::default();
    let mut key_buffer = GrowBuffer::storage(ctx, "keys", 16);
    let mut value_buffer = GrowBuffer::storage(ctx, "values", 16);
    key_buffer.upload(ctx, keys).unwrap();
    value_buffer.upload(ctx, values).unwrap();
    let mut encoder = ctx.device.create_command_encoder(&Default::default());
    sorter
        .record(
            ctx,
            &mut encoder,
            &mut uniforms,
            &mut scanner,
            key_buffer.buffer(),
            value_buffer.buffer(),
            keys.len() as u32,
            key_bits,
        )
        .unwrap();
    ctx.queue.submit([encoder.finish()]);
    let mut readback = Readback::new(ctx);
    let out = readback
        .read::<u32>(
            ctx,
            &[
                (key_buffer.buffer(), keys.len()),
                (value_buffer.buffer(), keys.len()),
            ],
        )
        .unwrap();
    (out[0].clone(), out[1].clone())
}

#[test]
fn radix_sort_matches_stable_cpu_sort() {
    let Some(ctx) = default_context_for_test() else {
        return;
    };
    let mut rng = rand::rngs::StdRng::seed_from_u64(11);
    for &(n, bits) in &[
        (0usize, 32u32),
        (1, 32),
        (5, 4),
        (1023, 11),
        (1024, 32),
        (1025, 7),
        (50_000, 32),
        (200_000, 12),
    ] {
        let mask = if bits == 32 {
            u32::MAX
        } else {
            (1u32 << bits) - 1
        };
        // Few distinct keys for small bit counts: many ties test stability.
        let keys: Vec<u32> = (0..n).map(|_| rng.random::<u32>() & mask).collect();
        let values: Vec<u32> = (0..n as u32).collect();
        let (sorted_keys, sorted_values) = gpu_sort(&ctx, &keys, &values, bits);
        let mut expected: Vec<(u32, u32)> = keys.iter().copied().zip(values).collect();
        expected.sort_by_key(|&(key, _)| key);
        let (expected_keys, expected_values): (Vec<u32>, Vec<u32>) = expected.into_iter().unzip();
        assert_eq!(sorted_keys, expected_keys, "keys, n = {n}, bits = {bits}");
        assert_eq!(
            sorted_values, expected_values,
            "values (stability), n = {n}, bits = {bits}"
        );
    }
}

#[test]
fn radix_sort_orders_positive_float_depth_bits() {
    let Some(ctx) = default_context_for_test() else {
        return;
    };
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    let depths: Vec<f32> = (0..10_000)
        .map(|_| rng.random_range(0.01f32..20.0))
        .collect();
    let keys: Vec<u32> = depths.iter().map(|d| d.to_bits()).collect();
    let values: Vec<u32> = (0..depths.len() as u32).collect();
    let (_, order) = gpu_sort(&ctx, &keys, &values, 32);
    let mut expected: Vec<u32> = values.clone();
    expected.sort_by(|&a, &b| depths[a as usize].total_cmp(&depths[b as usize]));
    assert_eq!(order, expected);
}

fn atomic_sums(ctx: &GpuContext, values: &[f32], bin_count: u32) -> Vec<f32> {
    let source = compose(
        ctx,
        &[include_str!("shaders/atomic_sum_test.wgsl")],
        &["bins"],
    );
    let kernel = Kernel::new(ctx, "atomic sum test", &source, "main").unwrap();
    let mut uniforms = UniformPool::default();
    let mut value_buffer = GrowBuffer::storage(ctx, "values", 16);
    value_buffer.upload(ctx, values).unwrap();
    let bins = GrowBuffer::storage(ctx, "bins", 4 * u64::from(bin_count));
    let params = uniforms
        .push(ctx, &[values.len() as u32, bin_count, 0, 0])
        .clone();
    let group = kernel.bind(
        ctx,
        &[
            (0, params.as_entire_binding()),
            (1, value_buffer.buffer().as_entire_binding()),
            (2, bins.buffer().as_entire_binding()),
        ],
    );
    let mut encoder = ctx.device.create_command_encoder(&Default::default());
    encoder.clear_buffer(bins.buffer(), 0, None);
    kernel.dispatch(ctx, &mut encoder, &group, groups(values.len() as u32, 256));
    ctx.queue.submit([encoder.finish()]);
    let mut readback = Readback::new(ctx);
    readback
        .read::<f32>(ctx, &[(bins.buffer(), bin_count as usize)])
        .unwrap()
        .remove(0)
}

#[test]
fn float_atomic_adds_are_exact_on_both_variants() {
    for force_cas_atomics in [false, true] {
        let Some(ctx) = context_for_test(ContextOptions { force_cas_atomics }) else {
            return;
        };
        assert!(!(ctx.native_float_atomics && force_cas_atomics));
        // Small integers and halves: every partial sum is exact in f32, so any order agrees.
        let values: Vec<f32> = (0..65_536)
            .map(|i| ((i * 7919) % 17) as f32 * 0.5 - 4.0)
            .collect();
        let bin_count = 5;
        let sums = atomic_sums(&ctx, &values, bin_count);
        let mut expected = vec![0f32; bin_count as usize];
        for (i, v) in values.iter().enumerate() {
            expected[i % bin_count as usize] += v;
        }
        assert_eq!(
            sums, expected,
            "native atomics: {}",
            ctx.native_float_atomics
        );
    }
}

#[test]
fn grow_buffer_grows_and_then_reuses() {
    let Some(ctx) = default_context_for_test() else {
        return;
    };
    let mut buffer = GrowBuffer::storage(&ctx, "grow", 1024);
    assert!(!buffer.ensure(&ctx, 1000).unwrap());
    assert!(buffer.ensure(&ctx, 10_000).unwrap());
    assert!(buffer.capacity() >= 10_000);
    assert!(!buffer.ensure(&ctx, 12_000).unwrap());
    assert_eq!(buffer.reallocations, 1);
    let too_big = ctx.limits.max_buffer_size + 1;
    assert!(matches!(
        buffer.ensure(&ctx, too_big),
        Err(crate::WgpuError::Limit { .. })
    ));
}

#[test]
fn adapter_is_described() {
    let Some(ctx) = default_context_for_test() else {
        return;
    };
    let line = ctx.describe();
    eprintln!("adapter: {line}");
    assert!(!ctx.info.name.is_empty());
}
