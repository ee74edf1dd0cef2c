//! The vertex of a least-squares parabola through sampled costs: where a 1-D cut of a cost
//! has its minimum between the samples (the long-axis polish, `biplane bench scan`).

use glam::{DMat3, DVec3};

/// The vertex of the least-squares parabola `y = a + b x + c x^2` through `(x, y)`, when it
/// opens upwards; `None` when it opens downwards, is flat or the samples do not fix it.
pub fn parabola_vertex(x: &[f64], y: &[f64]) -> Option<f64> {
    // Normal equations, centred on the mean x for conditioning.
    let n = x.len() as f64;
    let mx = x.iter().sum::<f64>() / n;
    let mut s = [0.0; 5];
    let mut t = [0.0; 3];
    for (&xi, &yi) in x.iter().zip(y) {
        let u = xi - mx;
        let mut p = 1.0;
        for (k, sk) in s.iter_mut().enumerate() {
            *sk += p;
            if k < 3 {
                t[k] += p * yi;
            }
            p *= u;
        }
    }
    let m = DMat3::from_cols_array(&[s[0], s[1], s[2], s[1], s[2], s[3], s[2], s[3], s[4]]);
    if m.determinant().abs() < 1e-12 {
        return None;
    }
    let abc = m.inverse() * DVec3::from_array(t);
    (abc.z > 0.0).then(|| mx - abc.y / (2.0 * abc.z))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_parabola_vertex_is_found_and_a_hill_is_refused() {
        let x = [-2.0, -1.0, 0.0, 1.0, 2.0];
        let y: Vec<f64> = x
            .iter()
            .map(|v| 3.0 + 0.5 * (v - 0.7) * (v - 0.7))
            .collect();
        let v = parabola_vertex(&x, &y).expect("opens upwards");
        assert!((v - 0.7).abs() < 1e-9, "{v}");
        let hill: Vec<f64> = y.iter().map(|v| -v).collect();
        assert_eq!(parabola_vertex(&x, &hill), None);
    }

    #[test]
    fn the_parabola_minimum_is_found_off_centre() {
        let x: Vec<f64> = (-3..=3).map(f64::from).collect();
        let y: Vec<f64> = x.iter().map(|v| 2.0 * (v - 0.4).powi(2) + 1.0).collect();
        let m = parabola_vertex(&x, &y).unwrap();
        assert!((m - 0.4).abs() < 1e-9, "{m}");
        let flat: Vec<f64> = x.iter().map(|v| -v * v).collect();
        assert_eq!(parabola_vertex(&x, &flat), None);
    }
}
