//! Whether the platform's `exp`, `sin` and `cos` (engine 1's) give the same
//! bits with and without the CPU's FMA: prints a hash of 2,000,000 values
//! of each, then the same for engine 2's own (`neural::det`). Run twice and
//! compare (docs/MODEL.md §7):
//! `cargo run --release -p neural --example platform_exp` and
//! `GLIBC_TUNABLES=glibc.cpu.hwcaps=-AVX2,-FMA cargo run --release -p neural --example platform_exp`.
use neural::det;

fn main() {
    let fnv = |h: u64, bits: u64| (h ^ bits).wrapping_mul(0x0000_0100_0000_01b3);
    let (mut e1, mut t1, mut e2, mut t2) = (0xcbf2_9ce4_8422_2325u64, 0, 0, 0);
    t1 = fnv(t1, 0);
    for i in 0..2_000_000 {
        let x = -20.0 + f64::from(i) * 0.000_021_3;
        e1 = fnv(e1, std::hint::black_box(x).exp().to_bits());
        let xf = (-7.0 + f64::from(i) * 0.000_007_13) as f32;
        let (s, c) = std::hint::black_box(xf).sin_cos();
        t1 = fnv(t1, u64::from(s.to_bits()) | u64::from(c.to_bits()) << 32);
        e2 = fnv(e2, u64::from(det::exp(x as f32).to_bits()));
        let (s, c) = det::sin_cos(xf);
        t2 = fnv(t2, u64::from(s.to_bits()) | u64::from(c.to_bits()) << 32);
    }
    println!("platform: exp {e1:016x}, sin/cos {t1:016x}");
    println!("engine 2: exp {e2:016x}, sin/cos {t2:016x}");
}
