-- grsh example: a turntable of one of the face demo's hairstyles — the head and its bob
-- turn once about the skull's vertical axis over the run's frames.
--
--   grsh --frames 1-24 examples/animation/turntable.lua            (turn-0001.png ... turn-0024.png)
--   grsh --frames 1-24 examples/animation/turntable.lua long 400   (another style, 400 x 400)
--   grsh slurm examples/animation/turntable.lua --frames 1-240 --tiles 4 --output /shared/turn
--
-- Every frame runs the script afresh with its own gr.frame_number(), so a frame depends
-- on its number alone: frame 17 rendered on its own, or as 4 tiles on 4 machines, is
-- frame 17 of the whole run. The hair is grown at a quarter of the demo's density to
-- keep each frame quick.

local here = (arg and arg[0] and arg[0]:match('(.*/)')) or './'
package.path = here .. '../lib/?.lua;' .. package.path
local face = require('face_scene')

local style = (arg and arg[1]) or 'bob'
local size = tonumber(arg and arg[2]) or 240

local first, last = gr.frame_range()
local frame = gr.frame_number()
-- One full turn over the run; frame `first` shows the demo's usual three-quarter view.
local turn = face.TURN + 360 * (frame - first) / (last - first + 1)

local hair, parts = face.grow(style, {density = face.DENSITY / 4})
local root = face.scene({hair, table.unpack(parts)}, turn)
gr.render(root, 'turn-%04d.png', size, size, face.EYE, face.VIEW, face.UP, face.FOV,
          face.AMBIENT, face.lights())
