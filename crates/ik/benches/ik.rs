//! Criterion benches of the LWA3 kinematics: FK (closed form and generic chain), the thesis and
//! arm-angle IK, the numeric fallback, and the parallel batch IK.
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use ik::{pose_from_matrix, Arm, Method};
use std::hint::black_box;

fn configs(n: usize, q3_zero: bool) -> Vec<[f64; 7]> {
    let mut s = 0x1234_5678_9abc_def1u64;
    let mut next = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..n)
        .map(|_| {
            let mut q: [f64; 7] = std::array::from_fn(|i| {
                let lim = if i % 2 == 0 { ik::arm::LWA3_ROLL_LIMIT } else { 1.97 };
                (2.0 * next() - 1.0) * lim
            });
            if q3_zero {
                q[2] = 0.0;
                q[3] = q[3].abs();
            }
            q
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let arm = Arm::lwa3(0.0).unwrap();
    let qs = configs(1000, false);
    let poses: Vec<_> = qs.iter().map(|q| pose_from_matrix(&arm.fk(q).unwrap()).unwrap()).collect();
    let thesis_poses: Vec<_> =
        configs(1000, true).iter().map(|q| pose_from_matrix(&arm.fk(q).unwrap()).unwrap()).collect();
    let mut g = c.benchmark_group("lwa3");
    g.throughput(Throughput::Elements(1));
    let mut i = 0;
    g.bench_function("fk_closed_form", |b| {
        b.iter(|| {
            i = (i + 1) % qs.len();
            black_box(arm.fk(black_box(&qs[i])).unwrap())
        })
    });
    g.bench_function("fk_chain", |b| {
        b.iter(|| {
            i = (i + 1) % qs.len();
            black_box(arm.chain().fk(black_box(&qs[i])).unwrap())
        })
    });
    g.bench_function("ik_thesis", |b| {
        b.iter(|| {
            i = (i + 1) % thesis_poses.len();
            black_box(arm.ik(black_box(&thesis_poses[i]), Method::Thesis, None).ok())
        })
    });
    g.bench_function("ik_arm_angle", |b| {
        b.iter(|| {
            i = (i + 1) % poses.len();
            black_box(arm.ik(black_box(&poses[i]), Method::ArmAngle, None).ok())
        })
    });
    g.bench_function("ik_arm_angle_with_ref", |b| {
        b.iter(|| {
            i = (i + 1) % poses.len();
            let r = &qs[(i + 1) % qs.len()];
            black_box(arm.ik(black_box(&poses[i]), Method::ArmAngle, Some(r)).ok())
        })
    });
    g.sample_size(20);
    g.bench_function("ik_numeric", |b| {
        b.iter(|| {
            i = (i + 1) % poses.len();
            black_box(arm.ik(black_box(&poses[i]), Method::Numeric, None).ok())
        })
    });
    g.finish();
    let mut g = c.benchmark_group("lwa3_batch");
    g.throughput(Throughput::Elements(poses.len() as u64));
    g.bench_function("ik_batch_arm_angle_1000", |b| {
        b.iter(|| black_box(arm.ik_batch(black_box(&poses), Method::ArmAngle, None).unwrap()))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
