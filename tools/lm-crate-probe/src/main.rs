//! Per-pixel overhead of the `levenberg-marquardt` crate (nalgebra, dynamic
//! sizes) against svbrdf-inspector's own solver (src/fit/lm.rs, by path), on the
//! same 8-parameter problem with 388 residuals and the same exact Jacobian.
#![allow(dead_code, clippy::all)]
#[path = "../../../src/fit/lm.rs"]
mod ours;
use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::{DVector, Dyn, Owned, U8, Vector};
use std::time::Instant;

const M: usize = 388;
const N: usize = 8;

#[derive(Clone)]
struct Data {
    x: Vec<f64>,
    y: Vec<f64>,
    v: Vec<f64>,
}

// value = p0 + exp(p1) exp(-(a^2 e^{-2 p2} + b^2 e^{-2 p3})) + p7 x,
// (a, b) = R(p6) (x - p4, y - p5)
fn eval(p: &[f64], x: f64, y: f64, jac: Option<&mut [f64]>) -> f64 {
    let (dx, dy) = (x - p[4], y - p[5]);
    let (s, c) = p[6].sin_cos();
    let (a, b) = (c * dx + s * dy, -s * dx + c * dy);
    let (ix, iy) = ((-2.0 * p[2]).exp(), (-2.0 * p[3]).exp());
    let q = a * a * ix + b * b * iy;
    let g = p[1].exp() * (-q).exp();
    if let Some(j) = jac {
        j[0] = 1.0;
        j[1] = g;
        j[2] = g * 2.0 * a * a * ix;
        j[3] = g * 2.0 * b * b * iy;
        // dq/dp4 = 2 a ix (-c) + 2 b iy (s)
        j[4] = -g * (2.0 * a * ix * -c + 2.0 * b * iy * s);
        j[5] = -g * (2.0 * a * ix * -s + 2.0 * b * iy * -c);
        // da/dp6 = b, db/dp6 = -a
        j[6] = -g * (2.0 * a * ix * b + 2.0 * b * iy * -a);
        j[7] = x;
    }
    p[0] + g + p[7] * x
}

fn data(k: u64) -> (Data, [f64; N]) {
    let mut s = 0x9e37_79b9_7f4a_7c15u64 ^ k.wrapping_mul(0x2545_f491_4f6c_dd1d);
    let mut rnd = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    let truth = [
        0.3,
        0.5 + rnd(),
        (0.15 + 0.1 * rnd()).ln(),
        (0.3 + 0.2 * rnd()).ln(),
        0.2 * rnd() - 0.1,
        0.2 * rnd() - 0.1,
        3.0 * rnd(),
        0.05,
    ];
    let (mut x, mut y, mut v) = (vec![], vec![], vec![]);
    for _ in 0..M {
        let (xi, yi) = (2.0 * rnd() - 1.0, 2.0 * rnd() - 1.0);
        x.push(xi);
        y.push(yi);
        v.push(eval(&truth, xi, yi, None) * (1.0 + 0.01 * (rnd() - 0.5)));
    }
    (Data { x, y, v }, truth)
}

fn start(t: &[f64; N]) -> [f64; N] {
    [
        t[0] + 0.1,
        t[1] - 0.3,
        t[2] + 0.3,
        t[3] - 0.2,
        t[4] + 0.05,
        t[5] - 0.05,
        t[6] + 0.2,
        0.0,
    ]
}

struct Crate {
    d: Data,
    p: Vector<f64, U8, Owned<f64, U8>>,
}
impl LeastSquaresProblem<f64, Dyn, U8> for Crate {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, U8>;
    type ParameterStorage = Owned<f64, U8>;
    fn set_params(&mut self, x: &Vector<f64, U8, Self::ParameterStorage>) {
        self.p.copy_from(x);
    }
    fn params(&self) -> Vector<f64, U8, Self::ParameterStorage> {
        self.p
    }
    fn residuals(&self) -> Option<DVector<f64>> {
        let p = self.p.as_slice();
        Some(DVector::from_iterator(
            M,
            (0..M).map(|i| eval(p, self.d.x[i], self.d.y[i], None) - self.d.v[i]),
        ))
    }
    fn jacobian(&self) -> Option<nalgebra::OMatrix<f64, Dyn, U8>> {
        let p = self.p.as_slice();
        let mut j = nalgebra::OMatrix::<f64, Dyn, U8>::zeros(M);
        let mut row = [0.0; N];
        for i in 0..M {
            eval(p, self.d.x[i], self.d.y[i], Some(&mut row));
            for k in 0..N {
                j[(i, k)] = row[k];
            }
        }
        Some(j)
    }
}

struct Ours<'a> {
    d: &'a Data,
}
impl ours::Problem for Ours<'_> {
    fn residuals(&mut self, p: &[f64; ours::MAX_PARAMS], out: &mut [f64]) {
        for i in 0..M {
            out[i] = eval(p, self.d.x[i], self.d.y[i], None) - self.d.v[i];
        }
    }
    fn jacobian(
        &mut self,
        p: &[f64; ours::MAX_PARAMS],
        n: usize,
        _r: &[f64],
        jac: &mut [f64],
        _s: &mut [f64],
    ) -> usize {
        let mut row = [0.0; N];
        for i in 0..M {
            eval(p, self.d.x[i], self.d.y[i], Some(&mut row));
            jac[i * n..i * n + n].copy_from_slice(&row[..n]);
        }
        1
    }
}

fn main() {
    let pixels = 4000;
    let sets: Vec<(Data, [f64; N])> = (0..pixels).map(|k| data(k as u64)).collect();
    // The bare model: residuals + Jacobian once per pixel, to price an iteration.
    let t = Instant::now();
    let mut sink = 0.0;
    let mut row = [0.0; N];
    for (d, tr) in &sets {
        let p = start(tr);
        for i in 0..M {
            sink += eval(&p, d.x[i], d.y[i], None);
            eval(&p, d.x[i], d.y[i], Some(&mut row));
            sink += row[3];
        }
    }
    let model_us = t.elapsed().as_secs_f64() * 1e6 / pixels as f64;
    let (mut c_evals, mut c_cost, mut c_time) = (0usize, 0.0, 0.0);
    let (mut o_evals, mut o_cost, mut o_time) = (0usize, 0.0, 0.0);
    for _round in 0..3 {
        let t = Instant::now();
        c_evals = 0;
        c_cost = 0.0;
        for (d, tr) in &sets {
            let p = start(tr);
            let prob = Crate {
                d: d.clone(),
                p: Vector::<f64, U8, Owned<f64, U8>>::from_column_slice(&p),
            };
            let (prob, rep) = LevenbergMarquardt::new().with_patience(30).minimize(prob);
            c_evals += rep.number_of_evaluations;
            c_cost += 2.0 * rep.objective_function;
            let _ = prob;
        }
        c_time = t.elapsed().as_secs_f64() * 1e6 / pixels as f64;
        let t = Instant::now();
        o_evals = 0;
        o_cost = 0.0;
        let mut ws = ours::LmWorkspace::default();
        for (d, tr) in &sets {
            let s = start(tr);
            let mut p = [0.0; ours::MAX_PARAMS];
            p[..N].copy_from_slice(&s);
            let rep = ours::solve_problem(
                &mut p,
                N,
                M,
                &mut ws,
                &ours::LmSettings {
                    max_iterations: 100,
                    tolerance: 1e-10,
                    ..ours::LmSettings::default()
                },
                &mut Ours { d },
                |_| {},
            );
            o_evals += rep.residual_calls;
            o_cost += rep.cost;
        }
        o_time = t.elapsed().as_secs_f64() * 1e6 / pixels as f64;
    }
    println!(
        "bare model (residuals + Jacobian, 388 obs): {model_us:.1} us per pixel (sink {:.0})",
        sink * 0.0
    );
    println!(
        "{:<28} {:>12} {:>16} {:>14}",
        "solver", "us / pixel", "evaluations/px", "mean cost"
    );
    println!(
        "{:<28} {:>12.1} {:>16.1} {:>14.4e}",
        "levenberg-marquardt 0.14",
        c_time,
        c_evals as f64 / pixels as f64,
        c_cost / pixels as f64
    );
    println!(
        "{:<28} {:>12.1} {:>16.1} {:>14.4e}",
        "ours (src/fit/lm.rs)",
        o_time,
        o_evals as f64 / pixels as f64,
        o_cost / pixels as f64
    );
}
