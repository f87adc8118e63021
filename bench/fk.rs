//! FK timing on one core: `cargo bench --bench fk`.
use std::hint::black_box;
use std::time::Instant;

use shadowmap::{Data, HandModel};

fn main() {
    let model = HandModel::shadow_hand();
    let mut data = Data::new(&model);
    let n = 200_000;
    // A deterministic spread of configurations inside the limits.
    let qs: Vec<f64> = (0..n * model.dof())
        .map(|i| {
            let j = i % model.dof();
            let t = ((i as f64) * 0.618_033_988_75).fract();
            model.lower[j] + t * (model.upper[j] - model.lower[j])
        })
        .collect();
    for round in 0..3 {
        let t = Instant::now();
        for q in qs.chunks(model.dof()) {
            model.forward(black_box(q), &mut data);
            black_box(&data.poses);
        }
        let per = t.elapsed().as_secs_f64() / n as f64;
        println!(
            "round {round}: FK of all {} links, {} joints: {:.3} us per configuration (one core)",
            model.links.len(),
            model.dof(),
            per * 1e6
        );
    }
}
