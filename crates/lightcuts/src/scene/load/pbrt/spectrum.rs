//! Spectra as linear sRGB: pbrt-v4's named metal and glass spectra as RGB
//! (or single-index) approximations, blackbody emitters, and sampled
//! `(wavelength, value)` spectra, integrated against an analytic fit of the
//! CIE 1931 colour-matching functions (Wyman, Sloan & Shirley 2013).

use crate::math::Vec3;

/// RGB approximations of pbrt-v4's named conductor spectra (`metal-X-eta`, `metal-X-k`).
/// The Al, Au, Ag and Cu values are the ones Bitterli's scenes and Mitsuba use.
pub(super) fn named_metal(name: &str) -> Option<Vec3> {
    let v = match name {
        "metal-Ag-eta" => [0.155265, 0.116723, 0.138342],
        "metal-Ag-k" => [4.828181, 3.122249, 2.146961],
        "metal-Al-eta" => [1.65746, 0.880369, 0.521229],
        "metal-Al-k" => [9.223869, 6.269523, 4.837001],
        "metal-Au-eta" => [0.143119, 0.374957, 1.442479],
        "metal-Au-k" => [3.98316, 2.385721, 1.603215],
        "metal-Cu-eta" => [0.200438, 0.924033, 1.102212],
        "metal-Cu-k" => [3.912949, 2.452848, 2.142188],
        "metal-CuZn-eta" => [0.444, 0.527, 1.094],
        "metal-CuZn-k" => [3.695, 2.765, 1.829],
        _ => return None,
    };
    Some(Vec3::from(v))
}

/// The refractive index at 587.6 nm (the d line) of pbrt-v4's named glasses.
pub(super) fn named_glass_eta(name: &str) -> Option<f32> {
    Some(match name {
        "glass-BK7" => 1.5168,
        "glass-BAF10" => 1.6700,
        "glass-FK51A" => 1.4866,
        "glass-LASF9" => 1.8503,
        "glass-F5" => 1.6727,
        "glass-F10" => 1.7283,
        "glass-F11" => 1.7847,
        _ => return None,
    })
}

/// Luminance (Y) of a linear sRGB colour.
pub(super) fn luminance(c: Vec3) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

/// A piecewise Gaussian with different widths left and right of its mean.
fn lobe(x: f64, mu: f64, s1: f64, s2: f64) -> f64 {
    let t = (x - mu) / if x < mu { s1 } else { s2 };
    (-0.5 * t * t).exp()
}

/// CIE 1931 x̄, ȳ, z̄ at wavelength `l` nm (Wyman et al.'s multi-lobe fit).
fn cmf(l: f64) -> [f64; 3] {
    [
        1.056 * lobe(l, 599.8, 37.9, 31.0) + 0.362 * lobe(l, 442.0, 16.0, 26.7) - 0.065 * lobe(l, 501.1, 20.4, 26.2),
        0.821 * lobe(l, 568.8, 46.9, 40.5) + 0.286 * lobe(l, 530.9, 16.3, 31.1),
        1.217 * lobe(l, 437.0, 11.8, 36.0) + 0.681 * lobe(l, 459.0, 26.0, 13.8),
    ]
}

/// Linear sRGB of CIE XYZ.
fn xyz_to_srgb([x, y, z]: [f64; 3]) -> Vec3 {
    Vec3::new(
        (3.2404542 * x - 1.5371385 * y - 0.4985314 * z) as f32,
        (-0.9692660 * x + 1.8760108 * y + 0.0415560 * z) as f32,
        (0.0556434 * x - 0.2040259 * y + 1.0572252 * z) as f32,
    )
}

/// XYZ of the spectrum `s` (a function of wavelength in nm) over 360–830 nm.
fn integrate(s: impl Fn(f64) -> f64) -> [f64; 3] {
    let mut acc = [0.0; 3];
    let mut l = 360.0;
    while l <= 830.0 {
        let v = s(l);
        let c = cmf(l);
        for i in 0..3 {
            acc[i] += v * c[i];
        }
        l += 1.0;
    }
    acc
}

/// Planck's law, up to a constant factor, at wavelength `l` nm and temperature `t` K.
fn planck(l: f64, t: f64) -> f64 {
    const C2: f64 = 1.438_776_877e7; // h·c/k in nm·K
    let x = C2 / (l * t);
    if x > 700.0 {
        return 0.0;
    }
    1.0 / (l.powi(5) * x.exp_m1())
}

/// A colour scaled to luminance 1 with negative components clipped (pbrt normalises
/// emission spectra to one nit).
fn unit_luminance(c: Vec3) -> Vec3 {
    let c = c.max(Vec3::ZERO);
    let y = luminance(c);
    if y > 0.0 && y.is_finite() {
        c / y
    } else {
        Vec3::ONE
    }
}

/// The colour of a blackbody at `kelvin`, normalised to luminance 1 (pbrt-v4's `blackbody L`).
pub(super) fn blackbody_rgb(kelvin: f32) -> Vec3 {
    let t = f64::from(kelvin.max(1.0));
    unit_luminance(xyz_to_srgb(integrate(|l| planck(l, t))))
}

/// Value of a piecewise-linear spectrum given as sorted `(wavelength, value)` pairs.
fn piecewise(pairs: &[(f32, f32)], l: f64) -> f64 {
    let l = l as f32;
    match pairs {
        [] => 0.0,
        [(_, v)] => f64::from(*v),
        _ => {
            if l <= pairs[0].0 {
                return f64::from(pairs[0].1);
            }
            for w in pairs.windows(2) {
                let ((l0, v0), (l1, v1)) = (w[0], w[1]);
                if l <= l1 {
                    let t = if l1 > l0 { (l - l0) / (l1 - l0) } else { 0.0 };
                    return f64::from(v0 + (v1 - v0) * t);
                }
            }
            f64::from(pairs[pairs.len() - 1].1)
        }
    }
}

/// An emission spectrum as a colour of luminance 1.
pub(super) fn sampled_illuminant_rgb(pairs: &[(f32, f32)]) -> Vec3 {
    let mut p = pairs.to_vec();
    p.sort_by(|a, b| a.0.total_cmp(&b.0));
    unit_luminance(xyz_to_srgb(integrate(|l| piecewise(&p, l))))
}

/// A reflectance (or index) spectrum as RGB: its colour under a 6504 K light,
/// divided channel by channel by that light's own colour, so that a constant
/// spectrum `c` gives exactly `(c, c, c)`.
pub(super) fn sampled_unbounded_rgb(pairs: &[(f32, f32)]) -> Vec3 {
    let mut p = pairs.to_vec();
    p.sort_by(|a, b| a.0.total_cmp(&b.0));
    let light = |l: f64| planck(l, 6504.0);
    let white = xyz_to_srgb(integrate(light));
    let c = xyz_to_srgb(integrate(|l| light(l) * piecewise(&p, l)));
    c / white
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blackbodies_have_unit_luminance_and_the_right_tint() {
        let d65ish = blackbody_rgb(6504.0);
        assert!((luminance(d65ish) - 1.0).abs() < 1e-4);
        // Near the sRGB white point: channels within 10% of each other.
        assert!(d65ish.max_element() / d65ish.min_element() < 1.1, "{d65ish}");
        let warm = blackbody_rgb(2700.0);
        assert!(warm.x > warm.y && warm.y > warm.z, "{warm}");
        let cold = blackbody_rgb(12000.0);
        assert!(cold.z > cold.y && cold.y > cold.x, "{cold}");
    }

    #[test]
    fn sampled_spectra() {
        let flat = sampled_unbounded_rgb(&[(400.0, 0.3), (700.0, 0.3)]);
        assert!((flat - Vec3::splat(0.3)).abs().max_element() < 1e-4, "{flat}");
        let red = sampled_unbounded_rgb(&[(400.0, 0.0), (580.0, 0.0), (620.0, 0.9), (700.0, 0.9)]);
        assert!(red.x > 0.5 && red.z < 0.1, "{red}");
        let l = sampled_illuminant_rgb(&[(300.0, 5.0), (800.0, 5.0)]);
        assert!((luminance(l) - 1.0).abs() < 1e-4);
        assert_eq!(named_metal("metal-Ag-k").map(|v| v.x > 4.0), Some(true));
        assert_eq!(named_glass_eta("glass-BK7"), Some(1.5168));
        assert_eq!(named_metal("metal-Pt-eta"), None);
    }
}
