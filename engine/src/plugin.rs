//! Plugins and the typed registry they fill.
//!
//! A plugin is a value with a `build` method that registers what it provides (bevy's
//! shape). Identity is by type: adding the same plugin twice is an error, and so is
//! registering two things of one kind under one name.

use std::any::TypeId;
use std::sync::Arc;

use crate::error::{EngineError, Result};
use crate::params::{ParamSet, ParamSpec};
use crate::traits::{
    Accelerator, Collider, ColliderFactory, ColliderShape, Primitive, Renderer, ShadowProviderFactory, StrandCompositor,
};

/// Something that adds primitives, accelerators or renderers to a [`Registry`].
pub trait Plugin: 'static {
    /// A short name for messages, e.g. `"embree"`.
    fn name(&self) -> &'static str;
    fn build(&self, registry: &mut Registry) -> Result<()>;
}

/// Makes primitives of one type from checked parameters. The shell exposes each factory
/// to scripts as `gr.<type_name>(node_name, {params})`.
pub trait PrimitiveFactory: Send + Sync {
    /// The script-visible name; a Lua identifier.
    fn type_name(&self) -> &str;
    /// One sentence for `--help`-style listings.
    fn summary(&self) -> &str;
    /// The parameter table; the shell checks scripts' tables against it.
    fn params(&self) -> &[ParamSpec];
    fn create(&self, params: &ParamSet, ctx: &PrimitiveContext<'_>) -> Result<Arc<dyn Primitive>>;
}

/// What a primitive factory may use while it builds (e.g. colliders for hair).
#[derive(Clone, Copy)]
pub struct PrimitiveContext<'a> {
    pub registry: &'a Registry,
}

struct Entry<T: ?Sized> {
    item: Arc<T>,
    plugin: &'static str,
}

/// Adds `item` to `list`, or says which plugin already registered that name.
fn insert<T: ?Sized>(
    list: &mut Vec<Entry<T>>,
    item: Arc<T>,
    name_of: impl Fn(&T) -> String,
    what: &'static str,
    plugin: &'static str,
) -> Result<()> {
    let name = name_of(&item);
    if let Some(e) = list.iter().find(|e| name_of(&e.item) == name) {
        return Err(EngineError::DuplicateName { what, name, by: e.plugin.into() });
    }
    list.push(Entry { item, plugin });
    Ok(())
}

/// Everything registered by plugins, by kind.
#[derive(Default)]
pub struct Registry {
    plugins: Vec<(TypeId, &'static str)>,
    current: Option<&'static str>,
    primitives: Vec<Entry<dyn PrimitiveFactory>>,
    accelerators: Vec<Entry<dyn Accelerator>>,
    renderers: Vec<Entry<dyn Renderer>>,
    colliders: Vec<Entry<dyn ColliderFactory>>,
    shadows: Vec<Entry<dyn ShadowProviderFactory>>,
    compositors: Vec<Entry<dyn StrandCompositor>>,
}

impl Registry {
    pub fn new() -> Registry {
        Registry::default()
    }

    /// Adds a plugin and runs its `build`.
    pub fn add<P: Plugin>(&mut self, plugin: P) -> Result<&mut Registry> {
        let id = TypeId::of::<P>();
        if self.plugins.iter().any(|(t, _)| *t == id) {
            return Err(EngineError::DuplicatePlugin(plugin.name().to_string()));
        }
        self.plugins.push((id, plugin.name()));
        let previous = self.current.replace(plugin.name());
        let result = plugin.build(self);
        self.current = previous;
        result.map(|()| self)
    }

    /// Names of the plugins added so far, in order.
    pub fn plugin_names(&self) -> Vec<&'static str> {
        self.plugins.iter().map(|(_, n)| *n).collect()
    }

    fn owner(&self) -> &'static str {
        self.current.unwrap_or("<application>")
    }

    pub fn register_primitive(&mut self, factory: impl PrimitiveFactory + 'static) -> Result<()> {
        let plugin = self.owner();
        insert(&mut self.primitives, Arc::new(factory), |e| e.type_name().to_string(), "primitive type", plugin)
    }

    pub fn register_accelerator(&mut self, accel: impl Accelerator + 'static) -> Result<()> {
        let plugin = self.owner();
        insert(&mut self.accelerators, Arc::new(accel), |e| e.name().to_string(), "accelerator", plugin)
    }

    pub fn register_renderer(&mut self, renderer: impl Renderer + 'static) -> Result<()> {
        let plugin = self.owner();
        insert(&mut self.renderers, Arc::new(renderer), |e| e.name().to_string(), "renderer", plugin)
    }

    pub fn register_collider_factory(&mut self, factory: impl ColliderFactory + 'static) -> Result<()> {
        let plugin = self.owner();
        insert(&mut self.colliders, Arc::new(factory), |e| e.name().to_string(), "collider factory", plugin)
    }

    pub fn register_shadow_provider_factory(&mut self, factory: impl ShadowProviderFactory + 'static) -> Result<()> {
        let plugin = self.owner();
        insert(&mut self.shadows, Arc::new(factory), |e| e.name().to_string(), "shadow provider factory", plugin)
    }

    /// The first registered shadow provider factory, if any.
    pub fn shadow_provider_factory(&self) -> Option<Arc<dyn ShadowProviderFactory>> {
        self.shadows.first().map(|e| e.item.clone())
    }

    pub fn register_strand_compositor(&mut self, compositor: impl StrandCompositor + 'static) -> Result<()> {
        let plugin = self.owner();
        insert(&mut self.compositors, Arc::new(compositor), |e| e.name().to_string(), "strand compositor", plugin)
    }

    /// The first registered strand compositor, if any.
    pub fn strand_compositor(&self) -> Option<Arc<dyn StrandCompositor>> {
        self.compositors.first().map(|e| e.item.clone())
    }

    /// A collider for `shape` from the first factory that handles it.
    pub fn collider(&self, shape: &ColliderShape) -> Result<Arc<dyn Collider>> {
        self.colliders
            .iter()
            .find_map(|e| e.item.collider(shape))
            .ok_or(EngineError::Missing { what: "collider for this shape", hint: "the ellipsoid plugin" })
    }

    pub fn primitive_factories(&self) -> impl Iterator<Item = &Arc<dyn PrimitiveFactory>> {
        self.primitives.iter().map(|e| &e.item)
    }

    pub fn primitive_factory(&self, type_name: &str) -> Option<&Arc<dyn PrimitiveFactory>> {
        self.primitive_factories().find(|f| f.type_name() == type_name)
    }

    /// The first registered accelerator.
    pub fn accelerator(&self) -> Result<Arc<dyn Accelerator>> {
        self.accelerators
            .first()
            .map(|e| e.item.clone())
            .ok_or(EngineError::Missing { what: "accelerator", hint: "the Embree plugin" })
    }

    /// The renderer of the given name, or the first registered one.
    pub fn renderer(&self, name: Option<&str>) -> Result<Arc<dyn Renderer>> {
        let found = match name {
            Some(n) => self.renderers.iter().find(|e| e.item.name() == n),
            None => self.renderers.first(),
        };
        found.map(|e| e.item.clone()).ok_or(EngineError::Missing { what: "renderer", hint: "the ray tracer plugin" })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct A;
    impl Plugin for A {
        fn name(&self) -> &'static str {
            "a"
        }
        fn build(&self, _: &mut Registry) -> Result<()> {
            Ok(())
        }
    }

    #[test]
    fn registering_a_plugin_twice_is_an_error() {
        let mut r = Registry::new();
        r.add(A).unwrap();
        let e = r.add(A).err().unwrap();
        assert!(e.to_string().contains("already registered"), "{e}");
        assert_eq!(r.plugin_names(), vec!["a"]);
    }
}
