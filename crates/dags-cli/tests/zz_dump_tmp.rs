// TEMPORARY debugging test (deleted after use)
#[test]
fn dump() {
    use tract_onnx::prelude::*;
    let raw = std::fs::read("/tmp/rust_tensor_bus.f32").unwrap();
    let t: Vec<f32> = raw.chunks(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
    let m = tract_onnx::onnx().model_for_path("/tmp/yolo_debug.onnx").unwrap()
        .with_input_fact(0, f32::fact([1usize, 3, 320, 320]).into()).unwrap();
    let m = if std::env::var("TYPED_ONLY").is_ok() { m.into_typed().unwrap() } else { m.into_optimized().unwrap() };
    let m = m.into_runnable().unwrap();
    let x = Tensor::from_shape(&[1usize, 3, 320, 320], &t).unwrap();
    let out = m.run(tvec!(x.into_tvalue())).unwrap();
    let mut all = Vec::new();
    for o in out.iter() {
        let c = o.cast_to::<f32>().unwrap();
        let v: Vec<f32> = c.to_plain_array_view::<f32>().unwrap().iter().copied().collect();
        all.extend_from_slice(&(v.len() as u64).to_le_bytes());
        for x in v { all.extend_from_slice(&x.to_le_bytes()); }
    }
    std::fs::write("/tmp/tract_inter.bin", &all).unwrap();
    eprintln!("outputs {}", out.len());
}
