//! Intersection over union of `[x, y, w, h]` boxes in pixels, with no +1 (the COCO and
//! MMDetection >= 2 convention).

/// Area of a box; zero for a box with negative size.
pub fn area(b: [f64; 4]) -> f64 {
    b[2].max(0.0) * b[3].max(0.0)
}

/// Area of the intersection of two boxes.
pub fn intersection(a: [f64; 4], b: [f64; 4]) -> f64 {
    let w = ((a[0] + a[2]).min(b[0] + b[2]) - a[0].max(b[0])).max(0.0);
    let h = ((a[1] + a[3]).min(b[1] + b[3]) - a[1].max(b[1])).max(0.0);
    w * h
}

/// IoU of two boxes; 0 when both are empty.
pub fn iou(a: [f64; 4], b: [f64; 4]) -> f64 {
    let inter = intersection(a, b);
    let union = area(a) + area(b) - inter;
    if union > 0.0 { inter / union } else { 0.0 }
}

/// The overlap pycocotools uses against a crowd region: intersection over the detection's area.
pub fn crowd_overlap(det: [f64; 4], crowd: [f64; 4]) -> f64 {
    let a = area(det);
    if a > 0.0 { intersection(det, crowd) / a } else { 0.0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iou_of_known_boxes() {
        let a = [0.0, 0.0, 10.0, 10.0];
        assert_eq!(iou(a, a), 1.0);
        // Half overlap along x: 50 / 150.
        assert!((iou(a, [5.0, 0.0, 10.0, 10.0]) - 1.0 / 3.0).abs() < 1e-12);
        // Touching edges share no area (no +1 pixel).
        assert_eq!(iou(a, [10.0, 0.0, 10.0, 10.0]), 0.0);
        // A box inside another: 4 / 100.
        assert!((iou(a, [3.0, 3.0, 2.0, 2.0]) - 0.04).abs() < 1e-12);
        assert_eq!(iou([0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]), 0.0);
        assert!((crowd_overlap([3.0, 3.0, 2.0, 2.0], a) - 1.0).abs() < 1e-12);
    }
}
