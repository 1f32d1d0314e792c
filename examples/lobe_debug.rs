use gonio::angles::retro_angle;
use gonio::raw::Sample;
use gonio_sim::models::Model;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
fn main() {
    let name = std::env::args().nth(1).unwrap_or("marking".into());
    let noise: f64 = std::env::args()
        .nth(2)
        .map(|s| s.parse().unwrap())
        .unwrap_or(0.02);
    let m = Model::preset(&name).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let mut v = Vec::new();
    for ti in (0..=8).map(|i| 10.0 * i as f64) {
        for phr in [0.0, 2.0, 5.0]
            .into_iter()
            .chain((1..=18).map(|i| 10.0 * i as f64))
        {
            for tr in (0..=17).map(|i| 5.0 * i as f64).chain([88.0, 89.0]) {
                if retro_angle(ti, phr, tr) < 2.5 {
                    continue;
                }
                let z: f64 = StandardNormal.sample(&mut rng);
                v.push(Sample {
                    ti,
                    phr,
                    tr,
                    q: m.q(ti, phr, tr) * (1.0 + noise * z),
                });
            }
        }
    }
    let tab = gonio::tabulate::tabulate(&v);
    let s = &tab.samples;
    let mut slices: Vec<(f64, &[Sample])> = vec![];
    let mut start = 0;
    for i in 1..=s.len() {
        if i == s.len() || s[i].ti != s[start].ti {
            slices.push((s[start].ti, &s[start..i]));
            start = i;
        }
    }
    let l = gonio::interp::lobe::fit(&slices);
    println!("{l:?}");
    if let Some(l) = l {
        for t in [10.0, 40.0, 80.0, 88.2] {
            let (lk, w) = l.params(t);
            println!(
                "θ {t}: K {:.3} w {:.2} | truth peak {:.3}",
                lk.exp(),
                w,
                m.q(t, 0.0, t) - m.q(t, 0.0, t + 15.0).min(m.q(t, 0.0, t - 15.0))
            );
        }
    }
}
