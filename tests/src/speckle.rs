//! Speckle under motion: the correlation of two frames' envelopes.

/// Pearson correlation of `a[r][c + dc]` with `b[r][c]` over the frame's
/// inner part (30 rows and 60 columns in from each side, where the PSF
/// sees only scattered samples).
pub fn shifted_correlation<T: Copy + Into<f64>>(
    a: &[T],
    b: &[T],
    (rows, cols): (usize, usize),
    dc: isize,
) -> f64 {
    let (mut pairs, margin) = (Vec::new(), 60isize);
    for r in 30..rows - 30 {
        for c in margin..cols as isize - margin {
            let i = r * cols + c as usize;
            pairs.push((a[i.wrapping_add_signed(dc)].into(), b[i].into()));
        }
    }
    let n = pairs.len() as f64;
    let (ma, mb) = pairs
        .iter()
        .fold((0.0, 0.0), |(x, y), (a, b)| (x + a / n, y + b / n));
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (a, b) in &pairs {
        sab += (a - ma) * (b - mb);
        saa += (a - ma).powi(2);
        sbb += (b - mb).powi(2);
    }
    sab / (saa * sbb).sqrt()
}
