use groot_core::env::Environment;
use groot_core::env::tabletop::{oracle::*, *};
use groot_core::seed::mix;
use image::{
    Delay, Frame as GFrame, RgbaImage,
    codecs::gif::{GifEncoder, Repeat},
};
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let f = tasks::Family::from_name(&a[1]).unwrap();
    let s: u64 = a[2].parse().unwrap();
    let mut env = Tabletop::new(TabletopConfig {
        width: 192,
        height: 192,
        ..Default::default()
    })
    .unwrap();
    env.reset(s, TaskSpec::Family(f)).unwrap();
    println!("{}", env.instruction());
    let mut oracle = Oracle::new(OracleConfig::default(), mix(s));
    let file = std::fs::File::create(&a[3]).unwrap();
    let mut enc = GifEncoder::new(file);
    enc.set_repeat(Repeat::Infinite).unwrap();
    let push = |env: &mut Tabletop, enc: &mut GifEncoder<std::fs::File>| {
        let fr = env.render_annotated();
        let rgba = RgbaImage::from_fn(fr.width, fr.height, |x, y| {
            let k = ((y * fr.width + x) * 3) as usize;
            image::Rgba([fr.rgb[k], fr.rgb[k + 1], fr.rgb[k + 2], 255])
        });
        enc.encode_frame(GFrame::from_parts(
            rgba,
            0,
            0,
            Delay::from_numer_denom_ms(100, 1),
        ))
        .unwrap();
    };
    push(&mut env, &mut enc);
    loop {
        let act = oracle.act(&env);
        let (_, done, ok) = env.advance(act);
        push(&mut env, &mut enc);
        if done {
            println!("success {ok} steps {}", env.steps());
            break;
        }
    }
}
