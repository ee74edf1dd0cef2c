//! Tests of batches and backend choice: a batch equals its requests one at a time, and the
//! automatic backend always gives a renderer.

use super::*;

#[test]
fn a_batch_equals_its_requests_rendered_one_at_a_time() {
    let mut rng = Rng(3);
    let (model, _) = blob_model(&mut rng);
    let mut requests = blob_requests(&mut rng, &model, 7);
    requests[2].level = 0;
    requests[2].roi = default_roi(&model, &requests[2].pose, &requests[2].camera, 0, 0.0).unwrap();
    let mut renderers: Vec<&dyn DrrRenderer> = vec![&CpuRenderer];
    if let Some(g) = gpu() {
        renderers.push(g);
    }
    for renderer in renderers {
        let batch = renderer.render(&model, &requests).unwrap();
        assert_eq!(batch.len(), requests.len());
        for (n, r) in requests.iter().enumerate() {
            let one = renderer.render(&model, std::slice::from_ref(r)).unwrap();
            assert_eq!(one.image(0), batch.image(n), "{}", renderer.description());
            assert_eq!(batch.rois[n], r.roi);
        }
        // Reusing the batch buffer for a smaller batch gives the same images.
        let mut reused = batch.clone();
        renderer
            .render_into(&model, &requests[3..5], &mut reused)
            .unwrap();
        assert_eq!(reused.image(0), batch.image(3));
        assert_eq!(reused.image(1), batch.image(4));
        let single = renderer
            .render_one(&model, &requests[2].pose, &requests[2].camera, None)
            .unwrap();
        assert_eq!(single.values, batch.image(2));
        assert_eq!(
            single.at(1, 2),
            batch.image(2)[2 * single.roi.width as usize + 1]
        );
    }
}

#[test]
fn auto_backend_always_gives_a_renderer() {
    let auto = create_renderer(Backend::Auto).unwrap();
    let cpu = create_renderer(Backend::Cpu).unwrap();
    assert!(cpu.description().starts_with("cpu"));
    let model = blob_model(&mut Rng(5)).0;
    let camera = look_at(DVec3::ZERO, DVec3::new(0.0, 0.0, -800.0), 1000.0, 64);
    let a = auto
        .render_one(&model, &Pose::IDENTITY, &camera, None)
        .unwrap();
    let b = cpu
        .render_one(&model, &Pose::IDENTITY, &camera, None)
        .unwrap();
    assert_eq!(a.roi, b.roi);
    assert!(max_abs(&a.values) > 0.0);
}
