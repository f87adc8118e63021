use shadowmap::collision::SelfCollision;
use shadowmap::retarget::{Engine, RetargetOptions};
use shadowmap::{Data, HandModel};
use std::sync::Arc;
use std::time::Instant;
fn main() {
    let model = Arc::new(HandModel::shadow_hand());
    let sc = Arc::new(SelfCollision::new(&model).unwrap());
    println!(
        "pairs {} allowed {} objects {}",
        sc.pairs.len(),
        sc.allowed.len(),
        sc.objects.len()
    );
    let mut data = Data::new(&model);
    let mut ws = sc.workspace();
    let qs: Vec<Vec<f64>> = (0..2000)
        .map(|i| {
            (0..24)
                .map(|j| {
                    let t = ((i * 24 + j) as f64 * 0.618034).fract();
                    model.lower[j] + t * (model.upper[j] - model.lower[j])
                })
                .collect()
        })
        .collect();
    let t = Instant::now();
    let mut s = 0.0;
    for q in &qs {
        s += sc.min_distance_at(&model, q, &mut data, &mut ws);
    }
    println!(
        "min_distance_at {:.2} us ({s})",
        t.elapsed().as_secs_f64() / 2000.0 * 1e6
    );
    let t = Instant::now();
    for q in &qs {
        model.forward(q, &mut data);
    }
    println!("forward {:.2} us", t.elapsed().as_secs_f64() / 2000.0 * 1e6);
    let mut out = Vec::new();
    let t = Instant::now();
    for q in &qs {
        model.forward(q, &mut data);
        sc.pose(&data, &mut ws);
        out.clear();
        sc.distances(&ws, 0.0, |_| true, &mut out);
    }
    println!(
        "forward+distances(0) {:.2} us",
        t.elapsed().as_secs_f64() / 2000.0 * 1e6
    );
    let mut opts = RetargetOptions::default();
    opts.solver.collision = false;
    let e = Engine::new(model.clone(), sc.clone(), opts).unwrap();
    let _ = e;
}
