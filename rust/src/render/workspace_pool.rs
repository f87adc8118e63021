//! A render [`Workspace`] kept per thread between calls: a call that draws
//! one crop would otherwise allocate (and page-fault in) the mesh scratch
//! afresh each time, which measured a fifth of a mesh crop's time.
use std::cell::RefCell;
use std::ops::{Deref, DerefMut};

use super::raster::Workspace;

thread_local! {
    static SPARE: RefCell<Option<Workspace>> = const { RefCell::new(None) };
}

/// This thread's spare workspace (or a new one), put back when dropped.
pub struct Pooled(Option<Workspace>);

impl Pooled {
    pub fn take() -> Self {
        Pooled(Some(
            SPARE.with(|s| s.borrow_mut().take()).unwrap_or_default(),
        ))
    }
}

impl Drop for Pooled {
    fn drop(&mut self) {
        let ws = self.0.take();
        // During thread teardown the slot may be gone: then just drop it.
        let _ = SPARE.try_with(|s| *s.borrow_mut() = ws);
    }
}

impl Deref for Pooled {
    type Target = Workspace;
    fn deref(&self) -> &Workspace {
        self.0.as_ref().expect("present until dropped")
    }
}

impl DerefMut for Pooled {
    fn deref_mut(&mut self) -> &mut Workspace {
        self.0.as_mut().expect("present until dropped")
    }
}
