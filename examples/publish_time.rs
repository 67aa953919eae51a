//! Time to publish a version of a 10^4-state library (bench/open100.mdp.json,
//! 5 goal policies, 64 γ, H = 256) after 1000 transitions, and its parts.
//!
//!     cargo run --release --example publish_time
use fechner::learning::estimate::{Base, Settings};
use fechner::learning::transition::Transition;
use fechner::offline::build::{build, BuildOptions};
use std::sync::Arc;
use std::time::Instant;

fn main() {
    let doc: serde_json::Value =
        serde_json::from_str(include_str!("../bench/open100.mdp.json")).expect("JSON");
    let lib = build(&doc, "open100", &BuildOptions::default(), &|_, _| {}).expect("build");
    let base = Base::new(Arc::new(lib), Settings::default()).expect("base");
    let mut est = base.fresh();
    let n = base.library().n_states() as u32;
    let mut rng = fechner::maths::rng::SplitMix64::new(3);
    let model = base.library().model().expect("model").mdp().clone();
    for _ in 0..1000 {
        let s = loop {
            let s = (rng.next_f64() * f64::from(n)) as u32 % n;
            if !model.terminal[s as usize] {
                break s;
            }
        };
        let a = (rng.next_f64() * 4.0) as u32 % 4;
        let s2 = (rng.next_f64() * f64::from(n)) as u32 % n;
        base.apply(
            &mut est,
            &Transition {
                s,
                a,
                r: 0.0,
                s2,
                done: false,
                prob: None,
            },
        );
    }
    for _ in 0..3 {
        let t = Instant::now();
        let _ = base.publish(&est).expect("publish");
        println!("publish: {:.3} s", t.elapsed().as_secs_f64());
    }
    let mdp = match &est {
        fechner::learning::estimate::Estimate::Counts(c) => c.to_mdp(&model),
        _ => unreachable!(),
    };
    let t = Instant::now();
    let p =
        fechner::maths::planning::make_policies(&mdp, &fechner::maths::policy::PolicySpec::Goals)
            .expect("goals");
    println!("goals VI: {:.3} s", t.elapsed().as_secs_f64());
    let t = Instant::now();
    let _ = fechner::maths::evaluate::evaluate_all(&mdp, &p, base.library().gammas(), 256, true);
    println!("evaluate: {:.3} s", t.elapsed().as_secs_f64());
}
