//! `igloo::io::image::parse_hdr` on arbitrary bytes: an `Ok` or an `Err`, never a panic, a
//! hang or an allocation beyond what `LoadLimits::max_pixels` allows; on `Ok`, an image of
//! the stated size whose texels are finite and `>= 0`.
#![no_main]

use igloo_fuzz::{check_image, load_limits, verbose};
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let limits = load_limits();
    let path = Path::new("fuzz.hdr");
    match igloo::io::image::parse_hdr(data, path, &limits) {
        Ok(image) => {
            if verbose() {
                eprintln!("ok: {} x {}", image.width, image.height);
            }
            check_image(&image, &limits, "hdr")
        }
        Err(e) => {
            if verbose() {
                eprintln!("error: {e}");
            }
            assert!(!e.message.is_empty(), "an error without a message");
            assert_eq!(e.path, path, "the error names another file");
        }
    }
});
