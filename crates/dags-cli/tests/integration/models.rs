//! Model inference through tract against the Python decoders' rules.
//!
//! Synthetic tests build output tensors by hand and check decoding, NMS, letterboxing and
//! resampling against analytic values (and against OpenCV's `cv2.resize` output on small
//! synthetic images, generated once and pasted below). Real-model tests run the shared
//! YOLOv8n-seg (int8) and YOLOX-Nano on the shared photos against
//! `tests/data/reference_detections.json`, the expectations the Python tests read too:
//! the reference person boxes (IoU >= 0.8), the other classes each model finds, and the
//! instances onnxruntime gives (tract: same classes, box IoU at least 0.95 for the float
//! YOLOX-Nano, 0.8 for the int8 YOLOv8n-seg). A missing shared folder fails; a missing model
//! file skips its test with a message (as tests/semantics/test_real_models.py does).

// Test helpers unwrap too: a failed unwrap is a failed test (clippy.toml covers #[test] fns).
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use dags_cli::instances::{mask_box, Instances};
use dags_cli::model::config::SemanticsDefaults;
use dags_cli::model::letterbox::{letterbox, Letterbox};
use dags_cli::model::nms::box_iou;
use dags_cli::model::resize::{resize_area_u8, resize_linear_u8, LinearF32};
use dags_cli::model::signature::{Dim, ImageInput, IoSignature, TensorInfo};
use dags_cli::model::yolo_seg::{inspect_seg_layout, YoloSegDecoder};
use dags_cli::model::yolox::YoloxDecoder;
use dags_cli::model::{box_crop_mask, inspect_model_kind, ModelKind, ModelSegmenter, Output};
use dags_core::mp::classes::COCO_CLASS_NAMES;
use serde_json::Value;

// ---------------------------------------------------------------- synthetic decoding

fn info(name: &str, shape: &[usize]) -> TensorInfo {
    TensorInfo {
        name: name.into(),
        shape: shape.iter().map(|&d| Dim::Fixed(d)).collect(),
        dtype: "tensor(float)".into(),
    }
}

fn input(w: usize, h: usize) -> ImageInput {
    ImageInput {
        name: "images".into(),
        channels_first: true,
        height: h,
        width: w,
    }
}

/// YOLOX raw head on a 64x64 input (8x8 + 4x4 + 2x2 = 84 anchors, 2 classes given as 80).
fn yolox_output(rows: &[(usize, [f32; 5], usize, f32)]) -> Output {
    let c = 85;
    let mut data = vec![0f32; 84 * c];
    for &(anchor, xywho, class, score) in rows {
        data[anchor * c..anchor * c + 5].copy_from_slice(&xywho);
        data[anchor * c + 5 + class] = score;
    }
    Output {
        shape: vec![1, 84, c],
        data,
    }
}

#[test]
fn yolox_raw_head_is_decoded_on_the_grids_and_suppressed_per_class() {
    let path = Path::new("synthetic.onnx");
    let sig = IoSignature {
        inputs: vec![info("images", &[1, 3, 64, 64])],
        outputs: vec![info("output", &[1, 84, 85])],
    };
    let defaults = SemanticsDefaults::builtin().unwrap();
    let probe = yolox_output(&[]);
    let dec = YoloxDecoder::new(
        path,
        &sig,
        input(64, 64),
        0.5,
        defaults.detector.clone(),
        &[probe],
    )
    .unwrap();
    assert!(dec.raw_head);
    let (ln2, ln4) = (2f32.ln(), 4f32.ln());
    // Anchor 2 * 8 + 3: stride-8 cell (3, 2): centre ((0.5 + 3) * 8, (0.5 + 2) * 8) = (28, 20),
    // size (2 * 8, 4 * 8); confidence 0.9 * 0.8 = 0.72.
    let out = yolox_output(&[
        (19, [0.5, 0.5, ln2, ln4, 0.9], 0, 0.8),
        (20, [0.0, 0.5, ln2, ln4, 0.9], 0, 0.7), // same class, IoU 0.6 with the first: suppressed
        (21, [0.0, 0.5, ln2, ln4, 0.9], 3, 0.6), // other class: kept
        (64, [0.5, 0.5, 0.0, 0.0, 0.5], 1, 0.9), // stride 16, confidence 0.45 <= 0.5: dropped
    ]);
    // A 128 x 64 frame letterboxes at scale 0.5 to the top-left: boxes double (and y2 = 72
    // clips to the frame).
    let lb = Letterbox::geometry(128, 64, 64, 64, false).unwrap();
    let det = dec.detect(&[out], &lb, 128, 64).unwrap();
    assert_eq!(det.class_ids, vec![0, 3]);
    assert!((det.confidence[0] - 0.72).abs() < 1e-6);
    let b = det.boxes[0];
    for (got, want) in b.iter().zip([40.0, 8.0, 72.0, 64.0]) {
        assert!((got - want).abs() < 1e-4, "{b:?}");
    }
    // Anchor 21 is cell (5, 2): x1 = (5 * 8 - 8) * 2.
    assert!((det.boxes[1][0] - 64.0).abs() < 1e-4);
}

#[test]
fn yolox_rejects_implausible_probes() {
    let path = Path::new("synthetic.onnx");
    let sig = IoSignature {
        inputs: vec![info("images", &[1, 3, 64, 64])],
        outputs: vec![info("output", &[1, 84, 85])],
    };
    let cfg = SemanticsDefaults::builtin().unwrap().detector;
    // Every anchor confident on the grey probe.
    let mut probe = yolox_output(&[]);
    for a in 0..84 {
        probe.data[a * 85 + 4] = 0.9;
        probe.data[a * 85 + 5] = 0.9;
    }
    let e = YoloxDecoder::new(path, &sig, input(64, 64), 0.5, cfg.clone(), &[probe])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("synthetic.onnx") && e.contains("plain grey probe"),
        "{e}"
    );
    // Scores outside [0, 1].
    let mut probe = yolox_output(&[]);
    probe.data[4] = 3.0;
    let e = YoloxDecoder::new(path, &sig, input(64, 64), 0.5, cfg.clone(), &[probe])
        .unwrap_err()
        .to_string();
    assert!(e.contains("in [0, 1]"), "{e}");
    // A raw head whose anchor count does not fit the grids.
    let probe = Output {
        shape: vec![1, 80, 85],
        data: vec![0.0; 80 * 85],
    };
    let e = YoloxDecoder::new(path, &sig, input(64, 64), 0.5, cfg, &[probe])
        .unwrap_err()
        .to_string();
    assert!(e.contains("80 anchors") && e.contains("84"), "{e}");
}

/// YOLO-seg on a 128x128 input: 5 anchors, 2 classes, 32x32 prototypes (`shape[1] <=
/// shape[3]` decides channels-first, so the grid must be at least 32 wide, as real exports'
/// 80x80 are); output0 channels first.
fn seg_outputs(
    anchors: &[([f32; 4], [f32; 2], f32)],
    proto0: impl Fn(usize, usize) -> f32,
) -> Vec<Output> {
    let (n, c, m) = (5, 4 + 2 + 32, 32);
    let mut pred = vec![0f32; c * n];
    for (a, (b, scores, coef0)) in anchors.iter().enumerate() {
        let mut row = vec![0f32; c];
        row[..4].copy_from_slice(b);
        row[4..6].copy_from_slice(scores);
        row[6] = *coef0;
        for (ch, v) in row.iter().enumerate() {
            pred[ch * n + a] = *v;
        }
    }
    let mut proto = vec![0f32; 32 * m * m];
    for y in 0..m {
        for x in 0..m {
            proto[y * m + x] = proto0(x, y);
        }
    }
    vec![
        Output {
            shape: vec![1, c, n],
            data: pred,
        },
        Output {
            shape: vec![1, 32, m, m],
            data: proto,
        },
    ]
}

fn seg_decoder(probe: &[Output], box_format: &str) -> YoloSegDecoder {
    let path = Path::new("synthetic.onnx");
    let sig = IoSignature {
        inputs: vec![info("images", &[1, 3, 128, 128])],
        outputs: vec![
            info("output0", &[1, 38, 5]),
            info("output1", &[1, 32, 32, 32]),
        ],
    };
    let layout = inspect_seg_layout(&sig, path, &probe[0].shape, &probe[1].shape).unwrap();
    let mut cfg = SemanticsDefaults::builtin().unwrap().yolo_seg;
    cfg.box_format = box_format.into();
    YoloSegDecoder::new(path, layout, input(128, 128), vec![0, 5], 0.5, cfg, probe).unwrap()
}

#[test]
fn yolo_seg_masks_are_sigmoid_of_prototypes_upsampled_and_cropped() {
    let probe = seg_outputs(&[([64.0, 64.0, 4.0, 4.0], [0.0, 0.0], 0.0)], |_, _| 0.0);
    let dec = seg_decoder(&probe, "auto");
    assert!(!dec.scores_are_logits && !dec.boxes_normalized);
    // Box (32, 48, 96, 80), class index 1 -> COCO 5 (bus); prototype 0 = +10 on the left 16
    // columns, -10 on the right: upsampled 4x with half-pixel centres, the logit is +2.5 at
    // input column 63 and -2.5 at 64.
    let out = seg_outputs(
        &[
            ([64.0, 64.0, 64.0, 32.0], [0.1, 0.9], 1.0),
            ([64.0, 64.0, 64.0, 32.0], [0.6, 0.3], 1.0),
        ],
        |x, _| if x < 16 { 10.0 } else { -10.0 },
    );
    let lb = Letterbox::geometry(128, 128, 128, 128, true).unwrap();
    let items = dec.decode(&out, &lb, 128, 128).unwrap();
    assert_eq!(items.len(), 2, "different classes are not suppressed");
    let bus = &items[0];
    assert_eq!((bus.class_id, bus.bbox), (5, [32.0, 48.0, 96.0, 80.0]));
    assert!((bus.confidence - 0.9f32 as f64).abs() < 1e-12);
    assert_eq!(bus.area(), 32 * 32);
    assert_eq!(mask_box(&bus.mask, 128, 128), [32.0, 48.0, 64.0, 80.0]);
    assert_eq!(items[1].class_id, 0);
}

#[test]
fn yolo_seg_probe_decides_logits_and_normalised_boxes() {
    // Normalised boxes (centres <= 2) and logit scores (negative values) on the probe.
    let probe = seg_outputs(&[([0.5, 0.5, 0.1, 0.1], [-5.0, -6.0], 0.0)], |_, _| 0.0);
    let dec = seg_decoder(&probe, "auto");
    assert!(dec.scores_are_logits && dec.boxes_normalized);
    let out = seg_outputs(&[([0.5, 0.5, 0.5, 0.25], [3.0, -3.0], 1.0)], |_, _| 10.0);
    let lb = Letterbox::geometry(256, 256, 128, 128, true).unwrap();
    let items = dec.decode(&out, &lb, 256, 256).unwrap();
    assert_eq!(items.len(), 1);
    let i = &items[0];
    assert!((i.confidence - (1.0 / (1.0 + (-3f32).exp())) as f64).abs() < 1e-6);
    // (64 ± 32, 64 ± 16) in input pixels, doubled to the 256x256 frame; the mask fills it.
    assert_eq!(i.bbox, [64.0, 96.0, 192.0, 160.0]);
    assert_eq!(i.area(), 128 * 64);
    // box_format "pixel" overrides the probe.
    assert!(!seg_decoder(&probe, "pixel").boxes_normalized);
}

#[test]
fn box_crop_mask_follows_the_box_convention() {
    let m = box_crop_mask(5, 4, [1.2, 0.0, 3.0, 2.5]);
    assert_eq!(mask_box(&m, 5, 4), [2.0, 0.0, 3.0, 3.0]);
}

// ---------------------------------------------------------------- OpenCV resampling

/// The synthetic image of the OpenCV cases: `(x·37 + y·91 + c·53 + x·y·7) mod 256`.
fn pattern(w: usize, h: usize) -> Vec<u8> {
    let mut out = Vec::with_capacity(w * h * 3);
    for y in 0..h {
        for x in 0..w {
            for c in 0..3 {
                out.push(((x * 37 + y * 91 + c * 53 + x * y * 7) % 256) as u8);
            }
        }
    }
    out
}

fn hex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

/// `cv2.resize(pattern, (dw, dh), interpolation=INTER_LINEAR | INTER_AREA)` with
/// opencv-python-headless 5.1 (x86-64).
const OPENCV_U8: &[(&str, usize, usize, usize, usize, &str)] = &[
    ("linear", 13, 9, 7, 5, "356a9f7f97836398b7ad487d5d926f5e76aa8abf5bab884940759b9aa3bbcf376d646d9b92c76a7e5b7388bd84b7366b79aebff2275c6ba0d5e3624d5c91c64e839b87bc507d869ee1497f79ae2c6f6a7aa85187984a7f828bc0815e7d376ca187ad5e8672a76f6398"),
    ("linear", 13, 9, 29, 17, "00356a063b70174c81275d92386da2497eb3598ec36a9fd47aafe48bc0f59cd1d1ace16ebdd727cd7537de13487c23581a346910457a20558a31669b4176ab5287bc6297cd73a8d484b97294c910a5da0fb5ea1fbcf1261b508521568b33689d4479a9568b99679c89798f988b7ea98486bb7497cc74a9b885ba7997b94ca8795dba3a6f7a4b813b5d92396f894b80795d7f7b6e6f8d75699e657bb0578cbb699e7b7aaf3c8cc1419dd253a4d9594b80b55287bc659acf78aed48cc1899fd43db29049c5455c973a704c4e832c618d3f748b52828f6581a27980b57894c977a7dc85baa698cd5babad42bf6255b4346969477c255a8d386d8c4b818b5f949b72a7af79aeb67bb08b83a8939895a7a787b1939c7b7fb146918155a64c6a874a7f525f943f74965388826894787d808d926ca17e81b66b96cb76aba78bc071a0ad64b47779b359817d6e6e4d7f5d626c727758876a669b567bb04e83b8abe033b4c23cca7352d13467834a70346179426b8e5974a56686bb6f9dd27eb3ba95ca6babc933c27a4ad82b608942773b588d3a6f995085a36794b37d9ec990abc099c172a3d02bb98141d0325890396e42508523588d72a7457b964e936b67a14a7f7662974a7aaf5d929c76ab858ea28ea68ba6a88a9f91a27485aa589d7f71b554888a6c715f845a6778687f61807e6398677bb05e93b476ab888fbe62a7937abf68929e7583738e6b6297621b507624577f3e6a99577eb36a98cd7db2e797cb9db0e54bcab443e4625dcc42747a5c8740749b5a87b5749acf87b47d9ace2bb3942ccc4245ac2a5f5a4479295e914378a45c91b776a4d190b7eba4d0a9b7ea57bff4383c71a6467b9b6297817daa6f998f8ab475a69e8c8983a8688e9971aa788ca9728f888e74749d66908282ab689d91847c769f5a858c68a16a839c6a827a85676c905d8776799f5f94847bb06a96cb7db2b398cd92a3d8856ca1d677acb594c95fb1d51bcf7f39ec2a569f3e73495b904378ad6095ca7db2b29bd05db8d222d57d3ff2275c9c4479476196497eb3679cd184b9b0a1d65abed028db7a45ef2d629a4a7f44689d5085ba6da2d778ade29cd17e91c67673a85e5e8b4f7d736e9b5c8d8977747196567f8a629e6d81a16a8783896f739c65928484b16da29a8c8482ab66669b77487d964b8098699f8188ad67a79549c27e30ab604f93426e76578c5876ab4d82b7bdf236a0d5435589631a4f833a6f9c5b8fb675aa728fc327ad9726cd4b46bc326470527d3e71995e8bb97fa5da98c58eb2e6437eb34532675f21527c416c9c60889c7aa85094c10db4752dd5294e9a34684e4d8231578c669b666196745489964e83ad70a58c92c76b76ab5c54894f62766284698490728783946681a654a38576c56499a4868b82a87e71a662639840708043925f659f52797e746c629362848684a679a7a05a9093396e8e2c612c62973a6a9f5e81b68099be96bd7dace03b72a75730657b3560955977ac76939a8cb758a6c32eca8252ed4075ac578c6b6da26c8e7583b133a09f28c45d4cc9376c874d824d64996388bd79ace19b7aafbf396ecc1f545d92c76b84b8915f94ab4674866b7161906e5b9090588db67173a8974e839a4b6e75716b618d71878a97ac87bca96297a63d728952676477646887778d849da676aba351869d326778588d537db26e80b5937db2a27cb18d95ca947fb4a7487dae1f5477467b406da26082b78795caa074a9b33d72a3315d6c5870467a87588dae6ba0d592699eba3166984368606a7b5186996499c07d95caa45d92c42c618c3e745551865c75aa6f9cd277ace1bd3d72ae407585477c6453886b7cb173a5da9983b8c15b90b253888a5a8f7871807e9a587bb04252876b2a5f9453669b7c6da28a8e8591b75c7fb460578c894772a77079ae967cb19d5489a52c6183487d5b71a64c81b6d80d42bc1d5273477c3b70a5659acf8fc4f9b883b8e23a6fbc4176736aa05f949489be4b98cd1c4f8446063b702f649a598ec383b895ade24c98ce404f846a2a5f945388bd7da9dea76095d1174c992f6450598e34699e"),
    ("linear", 13, 9, 40, 23, "00356a00356a0c4076174d8124588e2f65993c71a6487db25489be6094ca6ca1d678ade284b9ee90c5fa9cd1cfa8dd88b4e941c0c52acc7d36d83642ba194e73255a2c3166083d7214497e20558a2c6196386da24479ae5085ba5c91c6689dd274a9ce80b5878cc14098cd02a4d90eb0e51abcf126bcf126083d72083d7214487e20558a2c6196386d9c4479a15186a65d8cb16991bd7596c97ca0d581ace186b9ee90c5c89cd188a9dd49b5be35c17e41cd3e4db32559743166343d7214497b2055802d6285396b8d4570995175a55c7cb16089be6595ca6ca1c778ad8884b94891c6119dd21da9de29b5ea35b5ea352c60952c6095386da2457aaf5287bc5f94a66ca18b7aaf71879c76948183a1669191699e7676ab5c83b85b90a9689d8a75aa6c829e678f80749c628194598e76669b5773a84b80a5588d8a669b6f739a62807f6f8d657c8f558a7562975a6fa4477ca954898a61966c6ea3537bb06089be6d95ca7a95ca7a4f84b94f84b95d91c76b9fd478aee286bbb195c976a3d83cb0ab3cbe714acd3658a631666b3f74314d82265b8934698c42778f507f985e82a76c85b5758ec2789cd07baadf83b7ce91c6949ed459adc938bb8e46c95454c32d62893b704e497e22578a30658d3e73904c81955a8fa3689db176aabe76aabe73a89a73a89a81a1a8909ab79f94c69aa09e94af708dbe41989b44a66c53b53e62973c71694b803a5a8f34698f4378895186826089886f82967e7ba5827fb47b8ec3759dd277acc786bb9895ca6aa4c350b2955fc1666ec0487791577062666a4071674f6a765d63856a5f94636ea25c7cb2568bc0568bc096cb5996cb59a5a669b58078c55988a5637e7e72715882645d7b6e6d6e7e7d608e77699e6a78ad5d88bd6398a973a88382b75c92a855a28165b25b75a65085805f94596fa44a7fa85a8f9a6a9e8d79a48a89979a998aaaa185ab94948486a45e7fa9428f83529f5c62a83c71814c815b5c91366ba0366ba0afe424afe424bfa734cf6844e02955aa31666c42772d52872e63953f74a24f84af6092bf719fcf81ace08fbcbd9dcd7eaadd3fb9c02eca813fda424fc32b5e843c6b454c78285b873969984976a85984b96695ca73a5da81b6d592c797a2d758b3d928c49a39d45b49dc255a9d36675e47742157802157806ea3476ea3477f875891696aa24c7b8a588d6d6a9f4f7bb0588da5699e927bb07f8ca7879e9499b082aaa9879d97988084aa6286a060988371aa6583a45f8286717069835d5f855a71726c82607d875a8f756ba0627db2598eb66ba0997cb17c8eba679f9c79b17f8abd6798a07985828a73669b61669b612e636b2e636b3f667d526a8f646ea26a7fb46e92c772a4d981b7b494c982a6db4fb9bc4fcb8962de5774c3527d9164815f77855481926785a47989b78494a788a6748cb94296ae2da97c3fbb4a52b62f6484427751548931679844799c568ba0699ba77b9fb98ea3cb9fa9d6a2bba4a7ce71abdf41abdf41255a8f255a8f376c904b7f915e93927196a48497b79899ca9da9a99ebc7b9fcf4eaeb34fc18563d45876bd547e8f687f627b8059848c6d859f8086b28a91a58ca4788db74a96af38a9824bbc545eb93d6b8c506d5e636e42727455738768749b7879ae798cc17ba0d57eb3e191c6b3a5da85b7ec59b7ec59487db2487db25c919570a57784b95898a167ad827bc1648fac6e898e837d6f977076937c8a87909e7ba49d849891987985ac5b8ba359a0856eb46682af618690757a728a6d69906f7d84839177979a769a8e8b7c829f5d7ea64c928760a76975b1548993689d747cb15c91c270a5b684b9a998cd9d98cd9d6ca1d66ca1d680b59a95ca5cabe01ec0ab2ad56d3fea2f54bc34697e497e405e933e73a85489be699ed37eb3b193c873a8dd35bdc227d2843ce74651d3326795477c575c913c71a65186bb669bd07bb0c990c58aa6db4cbbd925d09b3ae55d4fea2f64ac44796e598e396ea34f84b96499ce78ade278ade290c59590c59585ba7a7bb05d70a541828b51996e67af517d9c5e787f746e628a636b8871817d8797739d987e928d947583aa588ba259a1866fb76985b3668b977c807a9276659a795b908f5085a55186a9679c8d7db27093ba58a99d4ebf8143cb683fae5d5592536b774c816d62976278ad588dc2588dc2b3e855b3e8558bbf5960955e366b63456a785c6f8f7374a67c8888809e5e85b534979d39ae7250c54867b14972875f775d777b58838b6f88a2868cb8949baf99b1859ec85a8fc44c6499633a6f79275c8a3d728f5489946b9b8c82a06299a538aca11ab17731b64c48b52a5f8b417661578c396ea2396ea2aadf41aadf417fb45852876f255a87356a924d829b6599a571a6827aaf5583b828979a2eaf6d46c7405db2406c85587558707e527f906a89a88292bf93a3b59cba88a5d25b98cd456ba04e3e735829596641627e586b966c799b76906e7fa8418bb322a38639bb5951ca32679d3c7070457a454e83454e83699f64699f645e947c538895487dad5c919d75aa868ec27080b5626a9f5753884b607a5a786f7391638c926f8686886f7ba159849e5e9d8876b6718fb77396a08b8a8aa47f78ae6f6da25862974263873c7b7155945a6da0517c896a717382656694617f8879977d92ac70a5a05a8f9543788a2e638a2e63295e88295e883e73a15489ba6a9fd483b8a79dd271b6eb3b90c5425a8f5824596e285a874170a05b86ba729e9f88b8699ed233b6bd2bd08745e9515fdb4376a55c8c6f76a2598e986fa46285ba2c9cb612b6802bcf4a45d4295d9e4373685c894175a05b8bba74a1d38daee3a378adb94277ce0e43ce0e434177ac4177ac5b74a97672a7906fa491868b8ea1708cbb5475aa64598e7e3d729949699e64679c7e6499867586838f6a81aa4e8fa552aa896cc46d87c35e93a75b908c598e7b6381787d657698497d9f4098845bb26875be5388a25085864e836f51866d6ba06a86bb6b9acf867eb3a06397ba487dba487d659acf659acf8079ae9b578cb6356a9b496b796571578076558a8e5a90a96095c4767eb3915c91ac3a6ea03f667d5b6c5b76725c8584788b9f9390baa482b7a96095af3e73a43662825167606c6d53807a6e86958a8cb19f87bba56499aa4277a82c6186477c646398497cb06481b68087bc9a8cc19a8cc1899cd1899cd19a72a7ab467bbc1a4f972e636b4a7f3f669b4d7aaf6a8bc0869cd19a81b6ac558abd295ea62c5a7a486b4e647d457a94578cb0689dcd7f90c59b6499b7386cb52a5b89466c5d637d467b92578caf699ecb7d9fd49a73a8b6477cc4265b98386d6c497e475c915878ad6a94c97aafe47aafe4ac5c91ac5c919f518790477c823c7177558a6c72a7628fc47789be947bb0b26ca2af6196a1568b924c81865b747c7865719557659962568b7f487d9c4f70a56c669b8a5b909661848b7e76819c6775aa68669b85588da25580b57375aa906ba0a55f949b518690427885396e77568c6874a95b90c45b90c4d01b50d01b50a4316676487d485f94577cb16e9acf84b8eda199cdbf6ba0dd3d72c4417696588d686fa4678a8e7ea85f94c63283b830568a4e275d6b2051863e689d5c7fb47798ad8db67fa4d451a3d83e75aa5c477c7a2e61964c78ad6a8ec38698cd9d6a9fb43c71c3174c95356a6753883b70a53b70a5d80d42d80d42a52a5f70487d3b669b5085ba6ea3d88cc1f6aa9cd1c9679ce73267c83a6f93588d5e76ab6095937eb35e9cd1298abf24558a43205561154a7f33689d5286bc70a5b78ec381ace14daee23478ae53447871255a8f4378ad6197cb80a5da9e70a5bc3b70d10f449c2e63674c8134699e34699e"),
    ("linear", 13, 9, 26, 18, "00356a093e731c51862e63984176ab5388bd669bd078ade28bc0f59dd2c7b0e55ac2b72cd54a3fa71c513a2f640c41761f548931669b4479ae568bc0699ed37bb0a58ec338a0d50ab3e81dbcf126174c8120558a34699e477ca15b90956e93988186ab858abf789dd27bb0b58fc469a2a74cb65b60993e734c518630658a43787d567b806a6f946d72a76186bb64999e77ac518bc0359ed348a8dd524479ae4f84b96499ce79aeb38ec368a3a84db85d629e437853588d386d924d828762878c777ca17c81b67196cb77acb18cc166a1a64bb65b609b407550558a356a8f4a7f8460958a75aa9f7fb4a972a79c7da2a79499be9ba0a592b75c999e43b0555a963b704d528734698e4b808562878c797ea38085ba779cd17db2b794c96eabb055c2676ca94e7360656a476c715e638864699e5b80b5578cc19fd449acb156c4696ead5277656a6f4e7378676c916f74a9688dc271a6ab89be63a2a74cba5f64a3487d5c619644799e5d9297769ba08e93b8979ca18fb459989d42b1565b993e7352578c2e63988dc2379a9f44b4595e9f4479595e9343789d5e9398789da29297bc9da2a797bc61a2a74cbc6166a64b7061666b4b7075656a8f7075aa6a8fc475aaaf8fc469a9ae53c4696eae5378686d72467b703a6f64486d7264698e7075aa6d92c779aeb395ca6fb1b65bcd7277b95e83757a7f61868b7e83a88a8f9486ab5092973cae53589a3f74565b9042779c5f94997ba0a5979cc1a3a8ad9fc4699dd247285d92376c9154898e72979c9095ba9ea3a89cc166aaaf54c86d72b65b8073787d61868b7f84a98d92978bb055999e43b75c61a54a6f62676c50757a6e73987c81b67a9fd488bdc2a6db80b5ea5f558abf659a9f85ba5fa4a94ec4696eb3587d73787d63888d8287ac92979c92b75ca1a64bc1666bb0557a70757a60858a7f84a98f94998fb4599ea348be6368ad52876d72a75d92b77cb1b68cc1b683b8ad83b88d85ba4f969b40b85d62a94e736a6f745c81867d82a78e939890b55aa1a64bc3686db4597e757a7f578c91588db2699ea38bc065acb146ce7348bf545980557a62679c6388bd6499ceb0e55a92c75c558a5f486d726b70957e838881a64b959a3fb85d62ab50756e737861868b8489ae979ca19abf647eb35841767b34698e578c917a9f749da237b0852ab3484d973c715a5f943b70a59ed34880b55a457a7f3a6f945f949974a97e79ae438d9237b2575ca74c716c717661868b868bb09ba0a5a0c56a84b94e497e533e636863688d787d827da24792973cb75c61ab407570457a53487d4b80754f8489558aaf6ca1a692c76c89be5350855a466b706d729784898e8aaf54a1a64bc76c71be6388858a8f6ba07572a73c898e33af5459a64b706c717663888d8a8fb4a075aaa73c71aa1f54396ea34d72a7757aaf8e939896bb607eb358477c813f6499676ca180858a88ad52a1a64bc96e73c1568b8a5f9472777c7a9f4493983dbb6065b4497e7c518664699e6d92c7858abfad5287c2376c669bd07b80b5a54a7f9f44696a6f7454898e5e93b8787db2a2477c9c4166666b7060858a8b90b5a57aafaf4479993e6363686d5d8287878cb1a176abac4176963b7060659a5a7fb48489be998ec39489be9a6fa4a53a6f91366b5d6297597eb3858abfa176abad4277993e6364696e50858a5c91b6787db2a4497ea0456a6c7176588d926398bd7f84b9ab5085a73c7173487d5f64996b90c571a6dbc1366ba83d72764b8063689d7196cb8e93c8bc6196ba4f84875c91757a7f83a84d70a54a3e73783b6095696ea3878c9194b95e82b75c50858a4d72a77b80b5986da2a63b7094396e61669b487db2d80d42af24595e53884c81b67bb0e5a99ed3d84d82c63b70756a9f63988d92c73c80b52a2f64591d52874c81b67aafa4a9de5397cc41467b7034699e6398cd9186bbc0356aae23585d528734699e"),
    ("linear", 26, 18, 13, 9, "4277ac93887d64998e756a9f867b70578c81a89d52796e634a7fb49bd045ac21563d72a78ec3787f74696ca196998e83867b7073689da0958a4d82777aafa4a75c515489bec1762b2e63989bd0857cb166857a6f8e8378978c8160958aa95e5372a79cbb706584b9ae8d427796cb805f5489a89d92796ea35e938883786da85d928d827772679c974c817cb1a661568bc67b706ba09590457ab56a9f766b60b76ca178ad62796ea37aaf647b70a57c71a67d72677e73687fb4694075aa81366bc277acb3689d90457a6da2574a7fb4a75c9184796ea1968b7e73685b9085786da2954a7f72a75c4f843970a55a699e5362974c5b908554897e8d8277867b707f7469786d6271a65b6a9f5463984d5c9146ad62978277ac578c816ca15681b66b968b80ab609580756a958a7faa5f947f74a95489be699e536a9f549b50854c81767db267ae63985f948990857a8176ab72679c63984d94497e457aaf76ab60"),
    ("linear", 50, 30, 17, 11, "78ade22d4f847baadf444c8196b13a5c497e93c85173467b90c57a9e44798dc2a32f58768abfba2c617388bdd1295e90a7ba1283b85aa378a46f8e6aa7647a7aaf597db2a16e699e5c6355a2d78c588dc35044799564777d8abf87699e5378ae943f74bd882a8e74a97d679c855b907e4f84774277716f6bd66d5fc56a53b3689da2b49b91a799809b976f8ec45e82764d76653c6a54d45d4398c20ab5e93fdb3f7440756e7561965485ba77ac4a9e4a79bf7aa97baa56aa487d3a6fa15e937f867fb4a4b51ab5ea3fea325ca5d84d4e83716a9fd4cd598e8f8f999241637a998278ad53578c41576ba0957f9da2515f7e89898abf4b44795f9595cacb4073b2679c5c85ba6fa4598e5d78ad629775818dba51868a86bb699e53807d79b54c8185916fa4598ea978ad62974c81aa6ba0558a80b52a9988bd75789050858cbc606a9f3b4972904b9c79957aaf64598ea2836da2568b80ca5e5fa5316680b5395b90c0756b9fc30b40cc2256d4396c1b5082316698487dae5f94c475aa6e8cc176a3d87eba5885d0603e3368543c716a4455804c6c965482acd05a8f6f598e738e2f9e497d6297b797cc919e356a4f84b99ed3888b46575b71a68abf7e5960597a6e9283ac4cc65c81669b8177a84a67936985a45875427694a066614f84a29d4c285d93afe51a366ca1beb261457aae7f985e53876a71a65a6e96627fb456c8205587bc14697bb0285d6fc5bf5284b9a64378ada1376cc1762b80b5d74075a9dc3469a4d0287d8fc43c7183d8306598cd2b"),
    ("area", 13, 9, 5, 4, "59839379829b7d7b84767f84749e7579807e90908e88866c7e7e878e958a739b7b7f807193917779846889647f8663928d6b91727983788886806499"),
    ("area", 12, 8, 3, 2, "70858a7e83887c8186768b8094797e82777c"),
    ("area", 26, 18, 13, 9, "4277ac93887d64998e756a9f867b70578c81a89d52796e634a7fb49bd045ac21563d72a78ec3787f74696ca196998e83867b7073689da0958a4d82777aafa4a75c515489bec1762b2e63989bd0857cb166857a6f8e8378978c8160958aa95e5372a79cbb706584b9ae8d427796cb805f5489a89d92796ea35e938883786da85d928d827772679c974c817cb1a661568bc67b706ba09590457ab56a9f766b60b76ca178ad62796ea37aaf647b70a57c71a67d72677e73687fb4694075aa81366bc277acb3689d90457a6da2574a7fb4a75c9184796ea1968b7e73685b9085786da2954a7f72a75c4f843970a55a699e5362974c5b908554897e8d8277867b707f7469786d6271a65b6a9f5463984d5c9146ad62978277ac578c816ca15681b66b968b80ab609580756a958a7faa5f947f74a95489be699e536a9f549b50854c81767db267ae63985f948990857a8176ab72679c63984d94497e457aaf76ab60"),
    ("area", 50, 30, 17, 11, "6684847b90937472867e8181829269716f8392a1696c507b90ab7a7e567a87998c77787171878c83967475798e848482847b717a88868c91738b7d7f8583817c95809494877e7a8b7472688c9f8c6e889474787a7c888c89718e7583887f64866f7a7a937b7275848a7a7878887d7d886c897f6b9380828c9276859775798a689d7f8d8b7c8790797f8493739a807d768588697a896e9d7c6d97778c8a866a7d7a93728e829978977773716b84757c6b837f7a92718978808b89838285787c6e736b828290788c8f87817e7b877b69679758578a96926e89887c6f6d756e8b8b6c6d945c578c617f778c8c7a72707a6a877e7778925d5a8f506f7f8b887f7d88728571868870a55a868f7888758384817396808c737ca16998538a8e6f86708a82776f897b80777893629756808a6b897e7e67896980749388837e79948e80877d7e6d7f6b807e78798b7986648e757a878989759589948262905f786d9b797476868d805f77748c72868382987b748f6f6c87817e8482767e8c77867e70987675906e6d8280887a6a728c6b84997d9377758f6f85a18161897990727691777e737c8888708e8f76a5919576727d819c9eaa888e6c677b858c92917f7772818889888f737d88957f838280867d89767b817c7d8297727e8881857e73819d9870575e93b0bc515871a09d93756f86877e7a87738d7b757781938a72847b82897f7e647d70a666707f966f949188869d824479a691386dc18d3680b5a85d73a88a676d847c719556857c9e627c71a4858c83"),
    ("area", 47, 31, 16, 10, "6a83817d93927670858083827d8f6f77727f8ca0706f507790ab7d7c577b899688767b7773848783977675758d868582748f878b896a89877e857e7a7e937f92928e837188807a66889190728e8d727c827788848c718c718488846b7d68817a81768d817d7c827c81816e9188689775808085857f896786916fa4738c867b8b8b7f748d94769d797773808f727f7e799d6d83778d646e78a98b7e83927d8873717284767b7b847061827489778d8b80817786757e7a7483717a6f8e668d8b907b867369906f63985f7e957489777684756e8d8e77658c8160955576966b856b7b857569828079648b77609549688f6575816e7b748f8593728086928a818276758370867e8271957489619571828b8b8d768f878c8163975e8565987580708773798878858982907e729373698b7e80847d777c8d758b7c709674778e6c6f8182817f6d7b8b6a869377907e788b7583857a9477798e777e77808c8873898b76a3939677737b819ea0aa888d6b687a8a8e948f7c7474858b8d898f727f8798818786866071858b867190778c7e79878d736c919a7d4f598eb4bd49567bae997f70778e78797c906a7b777f7e7d86857c9491567c99928e6d9d738e75829290588995545d91bc2c61c77c3297cc726a9ba37e72a182817d86699a5b8d6f636095"),
];

#[test]
fn uint8_resampling_matches_opencv_bit_for_bit() {
    let mut failures = Vec::new();
    for &(kind, sw, sh, dw, dh, want) in OPENCV_U8 {
        let src = pattern(sw, sh);
        let got = match kind {
            "linear" => resize_linear_u8(&src, sw, sh, 3, dw, dh),
            _ => resize_area_u8(&src, sw, sh, 3, dw, dh),
        };
        let want = hex(want);
        let off: Vec<usize> = (0..want.len()).filter(|&i| got[i] != want[i]).collect();
        let shown: Vec<(usize, u8, u8)> =
            off.iter().take(12).map(|&i| (i, got[i], want[i])).collect();
        if !off.is_empty() {
            failures.push(format!(
                "{kind} {sw}x{sh} -> {dw}x{dh}: {} of {} values differ, (index, got, OpenCV): {shown:?}",
                off.len(),
                want.len()
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// `cv2.resize(3 sin(0.7 x + 1.3 y) as float32, (dw, dh), interpolation=INTER_LINEAR)`.
const OPENCV_F32: &[(usize, usize, usize, usize, &[f32])] = &[
    (
        4,
        3,
        16,
        12,
        &[
            0.0,
            0.0,
            0.24158163,
            0.7247449,
            1.2079082,
            1.6910714,
            2.060615,
            2.316539,
            2.572463,
            2.828387,
            2.910509,
            2.8188286,
            2.7271485,
            2.635468,
            2.589628,
            2.589628,
            0.0,
            0.0,
            0.24158163,
            0.7247449,
            1.2079082,
            1.6910714,
            2.060615,
            2.316539,
            2.572463,
            2.828387,
            2.910509,
            2.8188286,
            2.7271485,
            2.635468,
            2.589628,
            2.589628,
            0.36133432,
            0.36133432,
            0.57017475,
            0.98785573,
            1.4055367,
            1.8232175,
            2.121435,
            2.3001885,
            2.4789424,
            2.657696,
            2.674951,
            2.5307066,
            2.3864627,
            2.2422185,
            2.1700966,
            2.1700966,
            1.084003,
            1.084003,
            1.2273611,
            1.5140774,
            1.8007934,
            2.0875096,
            2.2430744,
            2.2674875,
            2.2919006,
            2.316314,
            2.2038348,
            1.954463,
            1.7050914,
            1.4557195,
            1.3310337,
            1.3310337,
            1.8066716,
            1.8066716,
            1.8845474,
            2.040299,
            2.1960504,
            2.3518019,
            2.364714,
            2.2347867,
            2.1048594,
            1.9749318,
            1.7327186,
            1.3782191,
            1.0237199,
            0.66922045,
            0.49197096,
            0.49197096,
            2.5293403,
            2.5293403,
            2.5417335,
            2.5665207,
            2.5913072,
            2.616094,
            2.4863534,
            2.2020857,
            1.9178177,
            1.6335498,
            1.2616024,
            0.8019754,
            0.34234846,
            -0.117278576,
            -0.34709185,
            -0.34709185,
            2.7226534,
            2.7226534,
            2.6732905,
            2.574565,
            2.4758394,
            2.377114,
            2.1415412,
            1.7691213,
            1.3967013,
            1.0242813,
            0.6025915,
            0.13163206,
            -0.33932742,
            -0.8102869,
            -1.0457666,
            -1.0457666,
            2.3866107,
            2.3866107,
            2.279218,
            2.0644326,
            1.849647,
            1.6348616,
            1.330277,
            0.93589354,
            0.5415099,
            0.14712638,
            -0.24431396,
            -0.63281095,
            -1.0213078,
            -1.4098047,
            -1.6040533,
            -1.6040533,
            2.050568,
            2.050568,
            1.8851453,
            1.5543,
            1.2234545,
            0.89260924,
            0.51901287,
            0.10266569,
            -0.31368142,
            -0.73002857,
            -1.0912194,
            -1.3972539,
            -1.7032882,
            -2.0093226,
            -2.16234,
            -2.16234,
            1.7145255,
            1.7145255,
            1.4910728,
            1.0441674,
            0.5972621,
            0.1503568,
            -0.2922513,
            -0.7305621,
            -1.1688728,
            -1.6071835,
            -1.9381249,
            -2.161697,
            -2.3852684,
            -2.6088405,
            -2.7206264,
            -2.7206264,
            1.5465041,
            1.5465041,
            1.2940365,
            0.7891011,
            0.28416583,
            -0.2207695,
            -0.69788337,
            -1.147176,
            -1.5964686,
            -2.045761,
            -2.3615777,
            -2.5439184,
            -2.7262588,
            -2.9085994,
            -2.9997697,
            -2.9997697,
            1.5465041,
            1.5465041,
            1.2940365,
            0.7891011,
            0.28416583,
            -0.2207695,
            -0.69788337,
            -1.147176,
            -1.5964686,
            -2.045761,
            -2.3615777,
            -2.5439184,
            -2.7262588,
            -2.9085994,
            -2.9997697,
            -2.9997697,
        ],
    ),
    (
        11,
        7,
        5,
        3,
        &[
            2.2485342,
            0.64974344,
            -2.3431125,
            -0.81378245,
            2.156124,
            -2.6139631,
            -1.1699578,
            2.6961243,
            1.3587105,
            -2.454298,
            2.0030072,
            1.2531611,
            -2.0420616,
            -1.3961238,
            1.8357258,
        ],
    ),
    (
        5,
        4,
        7,
        13,
        &[
            0.0,
            1.1043732,
            2.2251377,
            2.9563491,
            2.6944056,
            1.9104865,
            1.0049645,
            0.0,
            1.1043732,
            2.2251377,
            2.9563491,
            2.6944056,
            1.9104865,
            1.0049645,
            0.77825856,
            1.5602572,
            2.249283,
            2.5056005,
            1.9201872,
            0.99493283,
            0.0734809,
            1.6676968,
            2.0812674,
            2.2768774,
            1.9904591,
            1.0353663,
            -0.051414073,
            -0.99107164,
            2.557135,
            2.6022775,
            2.304472,
            1.4753177,
            0.15054542,
            -1.0977609,
            -2.0556242,
            2.6321802,
            2.3351004,
            1.6799096,
            0.59895754,
            -0.6832083,
            -1.7242887,
            -2.428574,
            2.2185893,
            1.5950112,
            0.66405284,
            -0.49413383,
            -1.4863214,
            -2.0989249,
            -2.3865623,
            1.8049985,
            0.854922,
            -0.35180384,
            -1.5872252,
            -2.2894347,
            -2.473561,
            -2.3445508,
            1.1299884,
            0.048507664,
            -1.2008677,
            -2.29653,
            -2.6206965,
            -2.3904896,
            -1.9106578,
            0.019279893,
            -0.86844844,
            -1.7719432,
            -2.36619,
            -2.1655393,
            -1.544572,
            -0.8236291,
            -1.0914285,
            -1.7854044,
            -2.3430188,
            -2.43585,
            -1.7103821,
            -0.6986544,
            0.2633996,
            -2.0632985,
            -2.5877411,
            -2.8427098,
            -2.4968023,
            -1.3121196,
            0.041523356,
            1.2145498,
            -2.0632985,
            -2.5877411,
            -2.8427098,
            -2.4968023,
            -1.3121196,
            0.041523356,
            1.2145498,
        ],
    ),
];

#[test]
fn float_resampling_matches_opencv() {
    for &(sw, sh, dw, dh, want) in OPENCV_F32 {
        let src: Vec<f32> = (0..sh)
            .flat_map(|y| {
                (0..sw).map(move |x| ((x as f64 * 0.7 + y as f64 * 1.3).sin() * 3.0) as f32)
            })
            .collect();
        let got = LinearF32::new(sw, sh, dw, dh).resize(&src);
        for (i, (g, w)) in got.iter().zip(want).enumerate() {
            assert!(
                (g - w).abs() < 1e-5,
                "{sw}x{sh} -> {dw}x{dh} at {i}: {g} vs {w}"
            );
        }
    }
}

#[test]
fn letterbox_of_the_reference_photo_sizes() {
    let img = pattern(810, 1080);
    let (canvas, lb) = letterbox(&img, 810, 1080, 320, 320, true, true).unwrap();
    assert_eq!(
        (lb.resized_w, lb.resized_h, lb.pad_x, lb.pad_y),
        (240, 320, 40, 0)
    );
    assert!(canvas[..40 * 3].iter().all(|&v| v == 114));
    let (_, lb) = letterbox(&pattern(1280, 720), 1280, 720, 416, 416, false, false).unwrap();
    assert_eq!(
        (lb.resized_w, lb.resized_h, lb.pad_x, lb.pad_y),
        (416, 234, 0, 0)
    );
}

// ---------------------------------------------------------------- real models

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// `$DAGS_SHARED`, else `<repo>/../shared` (tests/conftest.py `shared_dir`); missing: fail.
fn shared() -> PathBuf {
    let path = std::env::var_os("DAGS_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo_root().join("../shared"));
    assert!(
        path.is_dir(),
        "shared test material not found at {} (set DAGS_SHARED)",
        path.display()
    );
    path
}

/// The model fixture, or None (the test is skipped with a message) when it is absent.
fn model(name: &str) -> Option<PathBuf> {
    let path = shared().join("models").join(name);
    if path.is_file() {
        Some(path)
    } else {
        eprintln!("skipped: model fixture {} is absent", path.display());
        None
    }
}

fn references() -> Value {
    let path = repo_root().join("tests/data/reference_detections.json");
    serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap()
}

fn load_rgb(name: &str) -> (Vec<u8>, usize, usize) {
    let img = image::open(shared().join("data/images").join(name))
        .unwrap()
        .to_rgb8();
    let (w, h) = (img.width() as usize, img.height() as usize);
    (img.into_raw(), w, h)
}

fn boxed(v: &Value) -> [f64; 4] {
    let a: Vec<f64> = v
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    [a[0], a[1], a[2], a[3]]
}

fn class_of(name: &str) -> i32 {
    COCO_CLASS_NAMES.iter().position(|c| *c == name).unwrap() as i32
}

/// Every onnxruntime instance has a tract instance of its class at box IoU >= the model's
/// `runtime_min_iou`, or with every edge within its `box_step_px` (input pixels, `scale` the
/// letterbox scale); unmatched instances on either side lie within its `threshold_margin` of
/// the threshold. Returns the smallest matched IoU.
fn assert_matches_onnxruntime(
    found: &[(i32, f64, [f64; 4])],
    expected: &[Value],
    refs: &Value,
    spec: &Value,
    scale: f64,
    what: &str,
) -> f64 {
    let margin = spec["threshold_margin"].as_f64().unwrap();
    let min_iou = spec["runtime_min_iou"].as_f64().unwrap();
    let step = spec["box_step_px"].as_f64().unwrap() / scale * (1.0 + 1e-6);
    let conf = refs["conf"].as_f64().unwrap();
    let mut unmatched: Vec<&(i32, f64, [f64; 4])> = found.iter().collect();
    let mut worst = 1.0f64;
    for e in expected {
        let (class, b, c) = (
            class_of(e["class"].as_str().unwrap()),
            boxed(&e["box"]),
            e["confidence"].as_f64().unwrap(),
        );
        let mut best: Option<(usize, f64, bool)> = None;
        for (k, f) in unmatched.iter().enumerate() {
            let iou = box_iou(f.2, b);
            let within_step = f.2.iter().zip(&b).all(|(x, y)| (x - y).abs() <= step);
            if f.0 == class && best.is_none_or(|(_, a, _)| iou > a) {
                best = Some((k, iou, within_step));
            }
        }
        match best {
            Some((k, iou, within_step)) if iou >= min_iou || within_step => {
                worst = worst.min(iou);
                unmatched.remove(k);
            }
            _ => assert!(
                c - conf < margin,
                "{what}: onnxruntime {e} has no tract match (best {best:?}) in {found:?}"
            ),
        }
    }
    for f in unmatched {
        assert!(
            f.1 - conf < margin,
            "{what}: tract instance {f:?} is not in onnxruntime's {expected:?}"
        );
    }
    worst
}

/// The letterbox scale of a `w` x `h` photo into the model's input.
fn letterbox_scale(model: &ModelSegmenter, w: usize, h: usize) -> f64 {
    let (iw, ih) = model.input_size();
    (ih as f64 / h as f64).min(iw as f64 / w as f64)
}

fn photos(refs: &Value) -> Vec<String> {
    let mut v: Vec<String> = refs["images"]
        .as_object()
        .unwrap()
        .keys()
        .cloned()
        .collect();
    v.sort();
    v
}

#[test]
fn yolov8n_seg_int8_through_tract_matches_references_and_onnxruntime() {
    let Some(path) = model("yolov8n_seg_320.onnx") else {
        return;
    };
    let refs = references();
    let name = "yolov8n_seg_320.onnx";
    let spec = &refs["models"][name];
    let start = std::time::Instant::now();
    let mut seg = ModelSegmenter::open(&path, "auto", 0.5).unwrap();
    eprintln!(
        "yolov8n-seg: opened in {:.0} ms",
        start.elapsed().as_secs_f64() * 1e3
    );
    assert_eq!(seg.kind(), ModelKind::YoloSeg);
    assert_eq!(seg.class_names()[0], "person");
    assert_eq!(seg.model_class_names().len(), 80);
    for photo in photos(&refs) {
        let expected = &refs["images"][&photo][name];
        let (rgb, w, h) = load_rgb(&photo);
        let start = std::time::Instant::now();
        let result = seg.segment(&rgb, None, w, h).unwrap();
        eprintln!(
            "yolov8n-seg {photo}: {} instances in {:.0} ms",
            result.items.len(),
            start.elapsed().as_secs_f64() * 1e3
        );
        assert_eq!((result.width, result.height), (w, h));
        for i in &result.items {
            assert_eq!(i.mask.len(), w * h);
            let inside = box_crop_mask(w, h, i.bbox);
            assert!(
                i.mask.iter().zip(&inside).all(|(&m, &b)| !m || b),
                "{photo}: mask leaves its box"
            );
        }
        if let Some(persons) = expected.get("persons") {
            for r in persons.as_array().unwrap() {
                let r = boxed(r);
                let best = result
                    .items
                    .iter()
                    .filter(|i| i.class_id == 0)
                    .max_by(|a, b| box_iou(a.bbox, r).partial_cmp(&box_iou(b.bbox, r)).unwrap())
                    .unwrap();
                assert!(
                    box_iou(best.bbox, r) >= spec["reference_min_iou"].as_f64().unwrap(),
                    "{photo}: {r:?} vs {:?}",
                    best.bbox
                );
                assert!(best.confidence > 0.5);
                let area = (best.bbox[2] - best.bbox[0]) * (best.bbox[3] - best.bbox[1]);
                let m = best.area() as f64;
                assert!(
                    0.25 * area < m && m < area,
                    "{photo}: person mask of {m} px in a box of {area}"
                );
            }
            assert_also_found(&result, expected, &photo);
        }
        let worst = assert_result_matches_onnxruntime(
            &result,
            expected,
            &refs,
            spec,
            letterbox_scale(&seg, w, h),
            &photo,
        );
        eprintln!("yolov8n-seg {photo}: min box IoU vs onnxruntime {worst:.4}");
    }
}

/// Every class the references list under `also` for this photo is among the instances.
fn assert_also_found(result: &Instances, expected: &Value, photo: &str) {
    for also in expected["also"].as_array().unwrap() {
        let c = class_of(also.as_str().unwrap());
        assert!(
            result.items.iter().any(|i| i.class_id == c),
            "{photo}: no {also}"
        );
    }
}

/// [`assert_matches_onnxruntime`] on a segmenter's output; returns the worst box IoU.
fn assert_result_matches_onnxruntime(
    result: &Instances,
    expected: &Value,
    refs: &Value,
    spec: &Value,
    scale: f64,
    photo: &str,
) -> f64 {
    let found: Vec<(i32, f64, [f64; 4])> = result
        .items
        .iter()
        .map(|i| (i.class_id, i.confidence, i.bbox))
        .collect();
    assert_matches_onnxruntime(
        &found,
        expected["onnxruntime"].as_array().unwrap(),
        refs,
        spec,
        scale,
        photo,
    )
}

#[test]
fn yolox_nano_through_tract_matches_references_and_onnxruntime() {
    let Some(path) = model("yolox_nano.onnx") else {
        return;
    };
    let refs = references();
    let name = "yolox_nano.onnx";
    let spec = &refs["models"][name];
    let mut det = ModelSegmenter::open(&path, "auto", 0.5).unwrap();
    assert_eq!(det.kind(), ModelKind::Detector);
    for photo in photos(&refs) {
        let expected = &refs["images"][&photo][name];
        let (rgb, w, h) = load_rgb(&photo);
        let start = std::time::Instant::now();
        let result = det.segment(&rgb, None, w, h).unwrap();
        eprintln!(
            "yolox-nano {photo}: {} instances in {:.0} ms",
            result.items.len(),
            start.elapsed().as_secs_f64() * 1e3
        );
        for i in &result.items {
            assert_eq!(
                i.mask,
                box_crop_mask(w, h, i.bbox),
                "{photo}: without depth the mask is the box"
            );
        }
        if let Some(persons) = expected.get("persons") {
            let people: Vec<_> = result
                .items
                .iter()
                .filter(|i| i.class_id == 0 && i.confidence > 0.5)
                .collect();
            assert!(people.len() >= persons.as_array().unwrap().len());
            for r in persons.as_array().unwrap() {
                let r = boxed(r);
                let best = people
                    .iter()
                    .map(|i| box_iou(i.bbox, r))
                    .fold(0.0, f64::max);
                assert!(
                    best >= spec["reference_min_iou"].as_f64().unwrap(),
                    "{photo}: {r:?} best IoU {best}"
                );
            }
            assert_also_found(&result, expected, &photo);
        }
        let worst = assert_result_matches_onnxruntime(
            &result,
            expected,
            &refs,
            spec,
            letterbox_scale(&det, w, h),
            &photo,
        );
        eprintln!("yolox-nano {photo}: min box IoU vs onnxruntime {worst:.4}");
    }
}

#[test]
fn model_kind_is_read_from_the_layout_and_backends_reject_each_others_models() {
    let (Some(seg), Some(det)) = (model("yolov8n_seg_320.onnx"), model("yolox_nano.onnx")) else {
        return;
    };
    assert_eq!(inspect_model_kind(&seg).unwrap(), ModelKind::YoloSeg);
    assert_eq!(inspect_model_kind(&det).unwrap(), ModelKind::Detector);
    let e = ModelSegmenter::open(&det, "yolo-seg", 0.5)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("yolox_nano.onnx") && e.contains("not a YOLO-seg export"),
        "{e}"
    );
    let e = ModelSegmenter::open(&seg, "detector", 0.5)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("yolov8n_seg_320.onnx") && e.contains("use the yolo-seg backend"),
        "{e}"
    );
}

#[test]
fn bad_model_files_are_named_in_the_error() {
    let dir = std::env::temp_dir().join(format!("dags-cli-models-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let missing = dir.join("missing.onnx");
    let e = ModelSegmenter::open(&missing, "auto", 0.5)
        .unwrap_err()
        .to_string();
    assert!(e.contains("missing.onnx") && e.contains("not found"), "{e}");
    let empty = dir.join("empty.onnx");
    std::fs::write(&empty, b"").unwrap();
    let e = ModelSegmenter::open(&empty, "auto", 0.5)
        .unwrap_err()
        .to_string();
    assert!(e.contains("empty.onnx") && e.contains("empty"), "{e}");
    let text = dir.join("text.onnx");
    std::fs::write(&text, b"this is not a protobuf model at all \xff\xff\xff").unwrap();
    let e = ModelSegmenter::open(&text, "auto", 0.5)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("text.onnx") && e.contains("not a loadable ONNX model"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
