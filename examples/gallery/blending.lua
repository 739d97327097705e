-- The seed's NoPixelBlend.png / PixelBlend.png pair: the same hair drawn as opaque lines
-- and with pixel blending (each strand covers a fraction `alpha` of the pixels it
-- crosses, blended back to front).
--   grsh examples/gallery/blending.lua     (writes no-pixel-blend.png and pixel-blend.png)
local style = require('lib.long_hair')
style.render(style.scene({blend = false}), 'no-pixel-blend.png')
style.render(style.scene({blend = true}), 'pixel-blend.png')
